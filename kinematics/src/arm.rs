//! A 6R arm in standard Denavit-Hartenberg form: forward kinematics and the geometric
//! Jacobian, both in the arm's base frame {O}.

use nalgebra::{Matrix3, Matrix6, Vector3};

use crate::KinematicsError;

/// Number of joints of the arm.
pub const JOINTS: usize = 6;

/// One row of a standard DH table (metres and radians):
/// `A_i = Rz(theta_i + theta_offset) Tz(d) Tx(a) Rx(alpha)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhRow {
    /// Link length `a` along the new x axis, m.
    pub a_m: f64,
    /// Link twist `alpha` about the new x axis, rad.
    pub alpha_rad: f64,
    /// Link offset `d` along the previous z axis, m.
    pub d_m: f64,
    /// Constant added to the joint angle, rad.
    pub theta_offset_rad: f64,
}

/// A rigid transform as rotation and translation (`p_parent = R p_child + t`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    /// Rotation of the child frame in the parent frame.
    pub rotation: Matrix3<f64>,
    /// Origin of the child frame in the parent frame.
    pub translation: Vector3<f64>,
}

impl Transform {
    /// The transform of a position and a row-major rotation, as plain arrays (the wire's
    /// and the files' spelling of a pose).
    pub fn from_arrays(position_m: &[f64; 3], rotation_rows: &[[f64; 3]; 3]) -> Self {
        Self {
            rotation: Matrix3::from_fn(|r, c| rotation_rows[r][c]),
            translation: Vector3::from(*position_m),
        }
    }

    /// The position and the row-major rotation as plain arrays ([`Self::from_arrays`] back).
    pub fn to_arrays(&self) -> ([f64; 3], [[f64; 3]; 3]) {
        let r = &self.rotation;
        (
            self.translation.into(),
            std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)])),
        )
    }

    /// The identity transform.
    pub fn identity() -> Self {
        Self {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// `self * other`: the child of `other` expressed in the parent of `self`.
    pub fn compose(&self, other: &Transform) -> Transform {
        Transform {
            rotation: self.rotation * other.rotation,
            translation: self.translation + self.rotation * other.translation,
        }
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Transform {
        let rt = self.rotation.transpose();
        Transform {
            rotation: rt,
            translation: -(rt * self.translation),
        }
    }
}

/// A 6R arm given by its standard DH table.
#[derive(Debug, Clone, PartialEq)]
pub struct Arm {
    rows: [DhRow; JOINTS],
}

impl Arm {
    /// An arm from its DH table; every value must be finite.
    pub fn new(rows: [DhRow; JOINTS]) -> Result<Self, KinematicsError> {
        for (i, r) in rows.iter().enumerate() {
            if ![r.a_m, r.alpha_rad, r.d_m, r.theta_offset_rad]
                .iter()
                .all(|v| v.is_finite())
            {
                return Err(KinematicsError::NonFinite {
                    what: format!("DH row of joint {}", i + 1),
                });
            }
        }
        Ok(Self { rows })
    }

    /// The DH table.
    pub fn rows(&self) -> &[DhRow; JOINTS] {
        &self.rows
    }

    /// The transform of link `i` (`A_i`) at joint angle `q_rad`.
    fn link(&self, i: usize, q_rad: f64) -> Transform {
        let r = &self.rows[i];
        let (st, ct) = (q_rad + r.theta_offset_rad).sin_cos();
        let (sa, ca) = r.alpha_rad.sin_cos();
        Transform {
            rotation: Matrix3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca),
            translation: Vector3::new(r.a_m * ct, r.a_m * st, r.d_m),
        }
    }

    /// The transform of every link (`A_1 .. A_6`, frame i in frame i-1) at joint angles
    /// `q_rad`: their product in order is [`Self::forward`].
    pub fn link_transforms(&self, q_rad: &[f64; JOINTS]) -> [Transform; JOINTS] {
        std::array::from_fn(|i| self.link(i, q_rad[i]))
    }

    /// Forward kinematics: the end-effector frame {E} in the base frame {O}.
    pub fn forward(&self, q_rad: &[f64; JOINTS]) -> Transform {
        let mut t = Transform::identity();
        for (i, q) in q_rad.iter().enumerate() {
            t = t.compose(&self.link(i, *q));
        }
        t
    }

    /// Forward kinematics and the geometric Jacobian in {O}: rows 0-2 map joint rates to the
    /// end effector's linear velocity, rows 3-5 to its angular velocity, both in {O}.
    pub fn forward_and_jacobian(&self, q_rad: &[f64; JOINTS]) -> (Transform, Matrix6<f64>) {
        let mut frames = [Transform::identity(); JOINTS];
        let mut t = Transform::identity();
        for (i, q) in q_rad.iter().enumerate() {
            frames[i] = t; // frame i-1 in 1-based DH numbering
            t = t.compose(&self.link(i, *q));
        }
        let mut jac = Matrix6::zeros();
        for (i, f) in frames.iter().enumerate() {
            let z: Vector3<f64> = f.rotation.column(2).into();
            let lin = z.cross(&(t.translation - f.translation));
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
        }
        (t, jac)
    }

    /// Yoshikawa's manipulability `sqrt(det(J J^T))` of the geometric Jacobian, which for a
    /// 6R arm is `|det J|` (m^3 / rad^3 for this arm's mix of linear and angular rows): zero
    /// at a singularity.
    pub fn manipulability(&self, q_rad: &[f64; JOINTS]) -> f64 {
        self.forward_and_jacobian(q_rad).1.determinant().abs()
    }
}
