//! The vehicle-manipulator system: vehicle pose, mount, end-effector pose and the exact
//! end-effector velocity map (the paper's eq. 1, corrected), its discrete model (eqs. 8-9) and
//! the error-rate model the MPC is built on.

use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3, Vector6};

use crate::arm::{Arm, Transform, JOINTS};
use crate::so3::{
    body_rates_from_euler_rates, euler_from_rotation, euler_rates_from_body_rates, exp_se3_body,
    left_jacobian_inverse, log_so3, rotation_from_euler, skew,
};

/// A vehicle pose `eta = [x, y, z, phi, theta, psi]` in the inertial NED frame {I}:
/// position in metres, Z-Y-X Euler angles in radians.
pub type Eta = Vector6<f64>;

/// A body velocity `nu = [u, v, w, p, q, r]` in the body frame {B} (m/s, rad/s).
pub type BodyVelocity = Vector6<f64>;

/// The transform of the body frame {B} in {I} from a pose `eta`.
pub fn transform_from_eta(eta: &Eta) -> Transform {
    Transform {
        rotation: rotation_from_euler(&Vector3::new(eta[3], eta[4], eta[5])),
        translation: Vector3::new(eta[0], eta[1], eta[2]),
    }
}

/// The pose `eta` of a transform (Euler angles as in [`euler_from_rotation`]).
pub fn eta_from_transform(t: &Transform) -> Eta {
    let e = euler_from_rotation(&t.rotation);
    Vector6::new(
        t.translation.x,
        t.translation.y,
        t.translation.z,
        e.x,
        e.y,
        e.z,
    )
}

/// Advances a body pose by a body velocity held constant over `dt_secs` (exact SE(3)
/// integration, never Euler-angle integration).
pub fn integrate_body_velocity(pose: &Transform, nu: &BodyVelocity, dt_secs: f64) -> Transform {
    let v = Vector3::new(nu[0], nu[1], nu[2]);
    let w = Vector3::new(nu[3], nu[4], nu[5]);
    let (dr, dp) = exp_se3_body(&v, &w, dt_secs);
    Transform {
        rotation: pose.rotation * dr,
        translation: pose.translation + pose.rotation * dp,
    }
}

/// Time derivative of `eta` for a body velocity `nu` (Fossen's kinematics):
/// `[R_IB v; T(eta2) w]`.
pub fn eta_rate(eta: &Eta, nu: &BodyVelocity) -> Eta {
    let eta2 = Vector3::new(eta[3], eta[4], eta[5]);
    let r = rotation_from_euler(&eta2);
    let p_dot = r * Vector3::new(nu[0], nu[1], nu[2]);
    let e_dot = euler_rates_from_body_rates(&eta2) * Vector3::new(nu[3], nu[4], nu[5]);
    Vector6::new(p_dot.x, p_dot.y, p_dot.z, e_dot.x, e_dot.y, e_dot.z)
}

/// Body angular velocity that moves the Euler angles at `eta2_rate` (the paper's printed
/// `J_ko(eta2)`), exposed for station keeping.
pub fn body_rates_for_euler_rates(eta2: &Vector3<f64>, eta2_rate: &Vector3<f64>) -> Vector3<f64> {
    body_rates_from_euler_rates(eta2) * eta2_rate
}

/// The arm's mount on the vehicle: the base frame {O} in the body frame {B}.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mount {
    /// `T_B^O`: rotation `R_B^O` and displacement `r_bo` (m) of {O} in {B}.
    pub body_to_base: Transform,
}

/// The whole system: arm and mount.
#[derive(Debug, Clone, PartialEq)]
pub struct Auvms {
    /// The manipulator.
    pub arm: Arm,
    /// Where it sits on the vehicle.
    pub mount: Mount,
}

/// Everything the controller needs about the end effector at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EeState {
    /// End-effector frame {E} in {I}.
    pub ee: Transform,
    /// Base frame {O} in {I}.
    pub base: Transform,
    /// `J_q`: spatial velocity `[p_dot_I; omega_I]` of {E} per joint rate.
    pub jac_q: Matrix6<f64>,
    /// `J_nu`: spatial velocity `[p_dot_I; omega_I]` of {E} per body velocity `nu`.
    pub jac_nu: Matrix6<f64>,
}

impl Auvms {
    /// End-effector frame {E} in {I} for a vehicle pose and joint angles.
    pub fn ee_transform(&self, vehicle: &Transform, q_rad: &[f64; JOINTS]) -> Transform {
        vehicle
            .compose(&self.mount.body_to_base)
            .compose(&self.arm.forward(q_rad))
    }

    /// End-effector pose `eta_ee = [x y z phi theta psi]` in {I}.
    pub fn ee_eta(&self, vehicle: &Transform, q_rad: &[f64; JOINTS]) -> Eta {
        eta_from_transform(&self.ee_transform(vehicle, q_rad))
    }

    /// The end-effector pose and the exact velocity map at one state:
    ///
    /// `p_dot_ee = R_IO J_v q_dot + R_IB v - R_IB S(r_be) w`,
    /// `omega_ee = R_IO J_w q_dot + R_IB w`,
    ///
    /// where `r_be = r_bo + R_BO p_oe(q)` is the end effector's position in {B} and
    /// `[v; w] = nu`. See kinematics/README.md for how this differs from the printed eq. (1).
    pub fn ee_state(&self, vehicle: &Transform, q_rad: &[f64; JOINTS]) -> EeState {
        let (arm_t, arm_j) = self.arm.forward_and_jacobian(q_rad);
        let base = vehicle.compose(&self.mount.body_to_base);
        let ee = base.compose(&arm_t);
        let r_io = base.rotation;
        let r_ib = vehicle.rotation;
        let mut jac_q = Matrix6::zeros();
        jac_q
            .fixed_view_mut::<3, 6>(0, 0)
            .copy_from(&(r_io * arm_j.fixed_view::<3, 6>(0, 0)));
        jac_q
            .fixed_view_mut::<3, 6>(3, 0)
            .copy_from(&(r_io * arm_j.fixed_view::<3, 6>(3, 0)));
        let r_be = self.mount.body_to_base.compose(&arm_t).translation;
        let mut jac_nu = Matrix6::zeros();
        jac_nu.fixed_view_mut::<3, 3>(0, 0).copy_from(&r_ib);
        jac_nu
            .fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(-(r_ib * skew(&r_be))));
        jac_nu.fixed_view_mut::<3, 3>(3, 3).copy_from(&r_ib);
        EeState {
            ee,
            base,
            jac_q,
            jac_nu,
        }
    }
}

impl EeState {
    /// The map from spatial velocity `[p_dot_I; omega_I]` to `eta_ee_dot`
    /// (`[p_dot_I; T(eta_ee2) R_EI omega_I]`).
    pub fn eta_rate_map(&self) -> Matrix6<f64> {
        let eta2 = euler_from_rotation(&self.ee.rotation);
        let mut m = Matrix6::identity();
        m.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(euler_rates_from_body_rates(&eta2) * self.ee.rotation.transpose()));
        m
    }

    /// The corrected eq. (1): `eta_ee_dot = [J_eta_q  J_eta_nu] [q_dot; nu]`, a 6x12 matrix.
    pub fn eta_velocity_map(&self) -> SMatrix<f64, 6, 12> {
        let m = self.eta_rate_map();
        let mut out = SMatrix::<f64, 6, 12>::zeros();
        out.fixed_view_mut::<6, 6>(0, 0)
            .copy_from(&(m * self.jac_q));
        out.fixed_view_mut::<6, 6>(0, 6)
            .copy_from(&(m * self.jac_nu));
        out
    }

    /// The discrete model of eqs. (8)-(9) with state `x = [q; eta_ee]` and input
    /// `u = [q_dot; nu]`: returns `B = dT [[I, 0], [J_eta_q, J_eta_nu]]`, so that
    /// `x_{k+1} = x_k + B u_k` to first order.
    pub fn discrete_model(&self, dt_secs: f64) -> SMatrix<f64, 12, 12> {
        let mut b = SMatrix::<f64, 12, 12>::zeros();
        b.fixed_view_mut::<6, 6>(0, 0)
            .copy_from(&Matrix6::identity());
        b.fixed_view_mut::<6, 12>(6, 0)
            .copy_from(&self.eta_velocity_map());
        b * dt_secs
    }
}

/// The pose error of an end effector against a target: `[p - p_d; log(R_d^T R)]`
/// (metres and a rotation vector in radians, the latter in the target's frame).
pub fn pose_error(ee: &Transform, target: &Transform) -> Vector6<f64> {
    let dp = ee.translation - target.translation;
    let dr = log_so3(&(target.rotation.transpose() * ee.rotation));
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// The paper's reported angle error: `acos((trace(R R_d^T) - 1) / 2)`, radians.
pub fn angle_error_rad(ee: &Matrix3<f64>, target: &Matrix3<f64>) -> f64 {
    (((ee * target.transpose()).trace() - 1.0) * 0.5)
        .clamp(-1.0, 1.0)
        .acos()
}

/// The linear error-rate model at one state: `e_dot = A_q q_dot + A_nu nu`, with `e` the
/// [`pose_error`] (SI units). The attitude rows use the exact inverse left Jacobian at the
/// current error, so the map is the true derivative at the linearisation point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorModel {
    /// The current error `e_0`.
    pub error: Vector6<f64>,
    /// `d e / d q_dot`.
    pub a_q: Matrix6<f64>,
    /// `d e / d nu`.
    pub a_nu: Matrix6<f64>,
}

impl ErrorModel {
    /// The error model of state `s` against `target`.
    pub fn new(s: &EeState, target: &Transform) -> Self {
        let error = pose_error(&s.ee, target);
        let e_r = Vector3::new(error[3], error[4], error[5]);
        let att = left_jacobian_inverse(&e_r) * target.rotation.transpose();
        Self::mapped(s, error, &att)
    }

    /// The model of `error` whose position rows are the spatial maps' linear rows and whose
    /// attitude rows are `att` times their angular rows (omega_I).
    fn mapped(s: &EeState, error: Vector6<f64>, att: &Matrix3<f64>) -> Self {
        let mut m = Matrix6::identity();
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(att);
        Self {
            error,
            a_q: m * s.jac_q,
            a_nu: m * s.jac_nu,
        }
    }
}

/// One axis of the end-effector frame {E}: the tool's axis (a water jet's direction).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ToolAxis {
    /// {E}'s x axis.
    X,
    /// {E}'s y axis (the reference arm's forward axis at its nominal configuration).
    Y,
    /// {E}'s z axis.
    Z,
}

impl ToolAxis {
    /// Every axis.
    pub const ALL: [ToolAxis; 3] = [ToolAxis::X, ToolAxis::Y, ToolAxis::Z];

    /// Its spelling in a configuration (`x`, `y`, `z`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::X => "x",
            Self::Y => "y",
            Self::Z => "z",
        }
    }

    /// The axis's column of {E}'s rotation: index 0, 1 or 2.
    pub fn index(self) -> usize {
        match self {
            Self::X => 0,
            Self::Y => 1,
            Self::Z => 2,
        }
    }

    /// The axis's direction in {I} for an end-effector rotation.
    pub fn direction(self, ee_rotation: &Matrix3<f64>) -> Vector3<f64> {
        ee_rotation.column(self.index()).into()
    }
}

impl std::str::FromStr for ToolAxis {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|a| a.as_str() == s)
            .ok_or_else(|| format!("'{s}' is not an axis of the end-effector frame: use x, y or z"))
    }
}

/// The error of a tool whose rotation about its own axis is free (a water jet): `[p - p_d;
/// u_d x u]`, with `u` the tool axis in {I} and `u_d` the reference axis (a unit vector in
/// {I}). The attitude part is perpendicular to both axes, of length the sine of the angle
/// between them: two degrees of freedom, the rotation about the tool axis costs nothing.
pub fn tool_axis_error(
    ee: &Transform,
    target_position: &Vector3<f64>,
    target_axis: &Vector3<f64>,
    axis: ToolAxis,
) -> Vector6<f64> {
    let dp = ee.translation - target_position;
    let c = target_axis.cross(&axis.direction(&ee.rotation));
    Vector6::new(dp.x, dp.y, dp.z, c.x, c.y, c.z)
}

impl ErrorModel {
    /// The error model of [`tool_axis_error`] at state `s`: the position rows as in
    /// [`ErrorModel::new`], the attitude rows `d(u_d x u)/dt = -[u_d]x [u]x omega_I`, exact.
    pub fn tool_axis(
        s: &EeState,
        target_position: &Vector3<f64>,
        target_axis: &Vector3<f64>,
        axis: ToolAxis,
    ) -> Self {
        let error = tool_axis_error(&s.ee, target_position, target_axis, axis);
        let u = axis.direction(&s.ee.rotation);
        Self::mapped(s, error, &-(skew(target_axis) * skew(&u)))
    }
}
