//! Rotations: skew matrices, the SO(3) and SE(3) exponential maps, the rotation vector (log),
//! Z-Y-X Euler angles and the Euler-rate transform of the marine convention.

use nalgebra::{Matrix3, Vector3};

/// The skew-symmetric matrix `S(x)` with `S(x) y = x × y` (the paper's `S(.)`).
pub fn skew(x: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -x.z, x.y, x.z, 0.0, -x.x, -x.y, x.x, 0.0)
}

/// Rotation about the x axis by `angle_rad`.
pub fn rot_x(angle_rad: f64) -> Matrix3<f64> {
    let (s, c) = angle_rad.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Rotation about the y axis by `angle_rad`.
pub fn rot_y(angle_rad: f64) -> Matrix3<f64> {
    let (s, c) = angle_rad.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Rotation about the z axis by `angle_rad`.
pub fn rot_z(angle_rad: f64) -> Matrix3<f64> {
    let (s, c) = angle_rad.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// The rotation of Z-Y-X Euler angles `[phi, theta, psi]` (roll, pitch, yaw):
/// `R = Rz(psi) Ry(theta) Rx(phi)`, mapping body-frame vectors into the inertial frame.
pub fn rotation_from_euler(euler_rad: &Vector3<f64>) -> Matrix3<f64> {
    let (sf, cf) = euler_rad.x.sin_cos();
    let (st, ct) = euler_rad.y.sin_cos();
    let (sp, cp) = euler_rad.z.sin_cos();
    Matrix3::new(
        cp * ct,
        cp * st * sf - sp * cf,
        cp * st * cf + sp * sf,
        sp * ct,
        sp * st * sf + cp * cf,
        sp * st * cf - cp * sf,
        -st,
        ct * sf,
        ct * cf,
    )
}

/// The Z-Y-X Euler angles `[phi, theta, psi]` of a rotation, with `theta` in
/// `[-pi/2, pi/2]` and `phi`, `psi` in `(-pi, pi]`.
pub fn euler_from_rotation(r: &Matrix3<f64>) -> Vector3<f64> {
    let theta = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    let phi = r[(2, 1)].atan2(r[(2, 2)]);
    let psi = r[(1, 0)].atan2(r[(0, 0)]);
    Vector3::new(phi, theta, psi)
}

/// Fossen's `T(eta2)`: maps a body-frame angular velocity `[p, q, r]` to Z-Y-X Euler rates
/// `[phi_dot, theta_dot, psi_dot]`. Singular at `theta = ±pi/2`.
pub fn euler_rates_from_body_rates(euler_rad: &Vector3<f64>) -> Matrix3<f64> {
    let (sf, cf) = euler_rad.x.sin_cos();
    let (st, ct) = euler_rad.y.sin_cos();
    let tt = st / ct;
    Matrix3::new(1.0, sf * tt, cf * tt, 0.0, cf, -sf, 0.0, sf / ct, cf / ct)
}

/// The inverse of [`euler_rates_from_body_rates`]: Euler rates to body angular velocity.
/// This is the matrix the paper prints as `J_ko(eta2)`.
pub fn body_rates_from_euler_rates(euler_rad: &Vector3<f64>) -> Matrix3<f64> {
    let (sf, cf) = euler_rad.x.sin_cos();
    let (st, ct) = euler_rad.y.sin_cos();
    Matrix3::new(1.0, 0.0, -st, 0.0, cf, ct * sf, 0.0, -sf, ct * cf)
}

/// The SO(3) exponential: the rotation of rotation vector `phi` (axis times angle, radians).
pub fn exp_so3(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = phi.norm_squared();
    let k = skew(phi);
    let (a, b) = if theta2 < 1e-12 {
        (1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0)
    } else {
        let theta = theta2.sqrt();
        (theta.sin() / theta, (1.0 - theta.cos()) / theta2)
    };
    Matrix3::identity() + k * a + k * k * b
}

/// The SO(3) logarithm: the rotation vector of `r`, with angle in `[0, pi]`.
pub fn log_so3(r: &Matrix3<f64>) -> Vector3<f64> {
    let cos_theta = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    let theta = cos_theta.acos();
    let w = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    );
    if theta < 1e-6 {
        // sin(theta)/theta ~ 1 - theta^2/6
        return w * (0.5 * (1.0 + theta * theta / 6.0));
    }
    if std::f64::consts::PI - theta < 1e-6 {
        // Near pi the antisymmetric part vanishes: take the axis from the symmetric part.
        let b = (r + Matrix3::identity()) * 0.5;
        let mut col = 0;
        for i in 1..3 {
            if b[(i, i)] > b[(col, col)] {
                col = i;
            }
        }
        let mut axis: Vector3<f64> = b.column(col).into();
        axis /= axis.norm();
        // Fix the sign from the (small) antisymmetric part where it is informative.
        if axis.dot(&w) < 0.0 {
            axis = -axis;
        }
        return axis * theta;
    }
    w * (theta / (2.0 * theta.sin()))
}

/// The inverse of the left Jacobian of SO(3) at rotation vector `phi`: if `Exp(phi(t))`
/// evolves as `d/dt Exp(phi) = S(w) Exp(phi)` (an angular velocity `w` in the left frame),
/// then `phi_dot = J_l^-1(phi) w`.
pub fn left_jacobian_inverse(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = phi.norm_squared();
    let k = skew(phi);
    let c = if theta2 < 1e-8 {
        1.0 / 12.0 + theta2 / 720.0
    } else {
        let theta = theta2.sqrt();
        1.0 / theta2 - (1.0 + theta.cos()) / (2.0 * theta * theta.sin())
    };
    Matrix3::identity() - k * 0.5 + k * k * c
}

/// The SE(3) exponential of a body twist `[v; w] * dt` held constant over `dt_secs`:
/// returns `(R_delta, p_delta)` such that the new pose is
/// `R' = R R_delta`, `p' = p + R p_delta`. Exact for a constant body velocity.
pub fn exp_se3_body(
    v: &Vector3<f64>,
    w: &Vector3<f64>,
    dt_secs: f64,
) -> (Matrix3<f64>, Vector3<f64>) {
    let phi = w * dt_secs;
    let rho = v * dt_secs;
    let theta2 = phi.norm_squared();
    let k = skew(&phi);
    let (b, c) = if theta2 < 1e-12 {
        (0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0)
    } else {
        let theta = theta2.sqrt();
        (
            (1.0 - theta.cos()) / theta2,
            (theta - theta.sin()) / (theta2 * theta),
        )
    };
    let vmat = Matrix3::identity() + k * b + k * k * c;
    (exp_so3(&phi), vmat * rho)
}

/// Wraps an angle to `(-pi, pi]`.
pub fn wrap_angle(angle_rad: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut a = angle_rad % two_pi;
    if a <= -std::f64::consts::PI {
        a += two_pi;
    } else if a > std::f64::consts::PI {
        a -= two_pi;
    }
    a
}
