//! Every velocity map of the crate against central finite differences of the exact pose map,
//! at random joint configurations and vehicle attitudes.

#![allow(clippy::expect_used, clippy::unwrap_used)]
// q0 = 1.5708 rad is the scenario's literal value, not an approximation of pi/2.
#![allow(clippy::approx_constant)]

use kinematics::so3::{
    body_rates_from_euler_rates, euler_from_rotation, euler_rates_from_body_rates, exp_so3,
    left_jacobian_inverse, log_so3, rotation_from_euler,
};
use kinematics::{
    eta_from_transform, eta_rate, integrate_body_velocity, pose_error, transform_from_eta,
    Transform,
};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use proptest::prelude::*;

const H: f64 = 1e-6;

/// The spatial velocity `[p_dot; omega]` between two poses a small step apart.
fn spatial_fd(plus: &Transform, minus: &Transform, h: f64) -> Vector6<f64> {
    let dp = (plus.translation - minus.translation) / (2.0 * h);
    let dw = log_so3(&(plus.rotation * minus.rotation.transpose())) / (2.0 * h);
    Vector6::new(dp.x, dp.y, dp.z, dw.x, dw.y, dw.z)
}

fn assert_close(a: &Matrix6<f64>, b: &Matrix6<f64>, tol: f64, what: &str) {
    let err = (a - b).abs().max();
    assert!(err < tol, "{what}: max abs difference {err:e}\n{a}\n{b}");
}

/// Central differences of an error of the end-effector pose: per joint rate, and per body
/// velocity component (the vehicle moved by exact integration).
fn error_rates_fd(
    sys: &kinematics::Auvms,
    veh: &Transform,
    q: &[f64; 6],
    err: impl Fn(&Transform) -> Vector6<f64>,
) -> (Matrix6<f64>, Matrix6<f64>) {
    let mut fd_q = Matrix6::zeros();
    let mut fd_nu = Matrix6::zeros();
    for j in 0..6 {
        let (mut qp, mut qm) = (*q, *q);
        qp[j] += H;
        qm[j] -= H;
        let d = (err(&sys.ee_transform(veh, &qp)) - err(&sys.ee_transform(veh, &qm))) / (2.0 * H);
        fd_q.set_column(j, &d);
        let mut nu = Vector6::zeros();
        nu[j] = 1.0;
        let d = (err(&sys.ee_transform(&integrate_body_velocity(veh, &nu, H), q))
            - err(&sys.ee_transform(&integrate_body_velocity(veh, &nu, -H), q)))
            / (2.0 * H);
        fd_nu.set_column(j, &d);
    }
    (fd_q, fd_nu)
}

prop_compose! {
    fn joints()(q in proptest::array::uniform6(-3.1f64..3.1)) -> [f64; 6] { q }
}

prop_compose! {
    fn vehicle()(
        p in proptest::array::uniform3(-2.0f64..2.0),
        roll in -1.2f64..1.2, pitch in -1.2f64..1.2, yaw in -3.1f64..3.1,
    ) -> Transform {
        transform_from_eta(&Vector6::new(p[0], p[1], p[2], roll, pitch, yaw))
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        rng_seed: proptest::test_runner::RngSeed::Fixed(20160516),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn arm_jacobian_matches_finite_differences(q in joints()) {
        let arm = kinematics::fixtures::reference_system().arm;
        let (_, jac) = arm.forward_and_jacobian(&q);
        let mut fd = Matrix6::zeros();
        for j in 0..6 {
            let (mut qp, mut qm) = (q, q);
            qp[j] += H;
            qm[j] -= H;
            fd.set_column(j, &spatial_fd(&arm.forward(&qp), &arm.forward(&qm), H));
        }
        assert_close(&jac, &fd, 1e-7, "arm Jacobian");
    }

    #[test]
    fn joint_map_matches_finite_differences(q in joints(), veh in vehicle()) {
        let sys = kinematics::fixtures::reference_system();
        let s = sys.ee_state(&veh, &q);
        let mut fd = Matrix6::zeros();
        for j in 0..6 {
            let (mut qp, mut qm) = (q, q);
            qp[j] += H;
            qm[j] -= H;
            fd.set_column(j, &spatial_fd(&sys.ee_transform(&veh, &qp), &sys.ee_transform(&veh, &qm), H));
        }
        assert_close(&s.jac_q, &fd, 1e-7, "J_q");
    }

    #[test]
    fn body_velocity_map_matches_finite_differences(q in joints(), veh in vehicle()) {
        let sys = kinematics::fixtures::reference_system();
        let s = sys.ee_state(&veh, &q);
        let mut fd = Matrix6::zeros();
        for j in 0..6 {
            let mut nu = Vector6::zeros();
            nu[j] = 1.0;
            let plus = integrate_body_velocity(&veh, &nu, H);
            let minus = integrate_body_velocity(&veh, &nu, -H);
            fd.set_column(j, &spatial_fd(&sys.ee_transform(&plus, &q), &sys.ee_transform(&minus, &q), H));
        }
        assert_close(&s.jac_nu, &fd, 1e-7, "J_nu");
    }

    #[test]
    fn euler_velocity_map_matches_finite_differences(q in joints(), veh in vehicle()) {
        let sys = kinematics::fixtures::reference_system();
        let s = sys.ee_state(&veh, &q);
        let e = eta_from_transform(&s.ee);
        // Stay clear of the Euler singularity of the end effector's own attitude.
        prop_assume!(e[4].abs() < 1.3);
        let map = s.eta_velocity_map();
        for j in 0..12 {
            let (plus, minus) = if j < 6 {
                let (mut qp, mut qm) = (q, q);
                qp[j] += H;
                qm[j] -= H;
                (sys.ee_eta(&veh, &qp), sys.ee_eta(&veh, &qm))
            } else {
                let mut nu = Vector6::zeros();
                nu[j - 6] = 1.0;
                (
                    sys.ee_eta(&integrate_body_velocity(&veh, &nu, H), &q),
                    sys.ee_eta(&integrate_body_velocity(&veh, &nu, -H), &q),
                )
            };
            let mut d = (plus - minus) / (2.0 * H);
            for a in 3..6 {
                // angles that wrapped across +-pi between the two samples
                let raw = plus[a] - minus[a];
                d[a] = kinematics::so3::wrap_angle(raw) / (2.0 * H);
            }
            let err = (map.column(j) - d).abs().max();
            prop_assert!(err < 1e-5 * (1.0 + d.abs().max()), "column {}: {:e}", j, err);
        }
    }

    #[test]
    fn error_model_matches_finite_differences(q in joints(), veh in vehicle(), dq in joints()) {
        let sys = kinematics::fixtures::reference_system();
        // A target near (but not at) the current pose, as in closed loop.
        let mut q_target = q;
        for i in 0..6 { q_target[i] += 0.05 * dq[i] / 3.1; }
        let target = sys.ee_transform(&veh, &q_target);
        let s = sys.ee_state(&veh, &q);
        let m = kinematics::ErrorModel::new(&s, &target);
        let (fd_q, fd_nu) = error_rates_fd(&sys, &veh, &q, |t| pose_error(t, &target));
        assert_close(&m.a_q, &fd_q, 1e-6, "A_q");
        assert_close(&m.a_nu, &fd_nu, 1e-6, "A_nu");
    }

    #[test]
    fn tool_axis_error_model_matches_finite_differences(q in joints(), veh in vehicle(), dq in joints(), axis in 0usize..3) {
        let sys = kinematics::fixtures::reference_system();
        let axis = kinematics::ToolAxis::ALL[axis];
        let mut q_target = q;
        for i in 0..6 { q_target[i] += 0.05 * dq[i] / 3.1; }
        let target = sys.ee_transform(&veh, &q_target);
        let p_d = target.translation;
        let u_d = axis.direction(&target.rotation);
        let err = |t: &Transform| kinematics::tool_axis_error(t, &p_d, &u_d, axis);
        let s = sys.ee_state(&veh, &q);
        let m = kinematics::ErrorModel::tool_axis(&s, &p_d, &u_d, axis);
        prop_assert!((m.error - err(&s.ee)).norm() < 1e-15);
        // The attitude error is perpendicular to the reference axis: two degrees of freedom.
        prop_assert!(m.error.fixed_rows::<3>(3).dot(&u_d).abs() < 1e-12);
        let (fd_q, fd_nu) = error_rates_fd(&sys, &veh, &q, err);
        assert_close(&m.a_q, &fd_q, 1e-6, "A_q (tool axis)");
        assert_close(&m.a_nu, &fd_nu, 1e-6, "A_nu (tool axis)");
    }

    #[test]
    fn a_rotation_about_the_tool_axis_is_no_error(q in joints(), veh in vehicle(), angle in -3.0f64..3.0, axis in 0usize..3) {
        let sys = kinematics::fixtures::reference_system();
        let axis = kinematics::ToolAxis::ALL[axis];
        let ee = sys.ee_transform(&veh, &q);
        let mut w = Vector3::zeros();
        w[axis.index()] = angle;
        let turned = Transform { rotation: ee.rotation * exp_so3(&w), translation: ee.translation };
        let e = kinematics::tool_axis_error(&turned, &ee.translation, &axis.direction(&ee.rotation), axis);
        prop_assert!(e.norm() < 1e-12, "{}", e);
    }

    #[test]
    fn eta_rate_matches_integration(veh in vehicle(), nu in proptest::array::uniform6(-1.0f64..1.0)) {
        let nu = Vector6::from(nu);
        let eta = eta_from_transform(&veh);
        prop_assume!(eta[4].abs() < 1.3);
        let plus = eta_from_transform(&integrate_body_velocity(&veh, &nu, H));
        let minus = eta_from_transform(&integrate_body_velocity(&veh, &nu, -H));
        let mut d = (plus - minus) / (2.0 * H);
        for a in 3..6 { d[a] = kinematics::so3::wrap_angle(plus[a] - minus[a]) / (2.0 * H); }
        let err = (eta_rate(&eta, &nu) - d).abs().max();
        prop_assert!(err < 1e-5, "{:e}", err);
    }

    #[test]
    fn transforms_compose_with_their_inverses(a in vehicle(), b in vehicle()) {
        let ab = a.compose(&b);
        let back = ab.compose(&b.inverse());
        prop_assert!((back.rotation - a.rotation).abs().max() < 1e-12);
        prop_assert!((back.translation - a.translation).abs().max() < 1e-12);
        let id = a.compose(&a.inverse());
        prop_assert!((id.rotation - Matrix3::identity()).abs().max() < 1e-12);
    }

    #[test]
    fn euler_round_trip(roll in -3.1f64..3.1, pitch in -1.5f64..1.5, yaw in -3.1f64..3.1) {
        let e = Vector3::new(roll, pitch, yaw);
        let back = euler_from_rotation(&rotation_from_euler(&e));
        prop_assert!((back - e).abs().max() < 1e-9);
        let t = euler_rates_from_body_rates(&e) * body_rates_from_euler_rates(&e);
        prop_assert!((t - Matrix3::identity()).abs().max() < 1e-9);
    }

    #[test]
    fn log_inverts_exp(w in proptest::array::uniform3(-1.0f64..1.0), scale in 0.0f64..3.1) {
        let w = Vector3::from(w);
        prop_assume!(w.norm() > 1e-3);
        let phi = w / w.norm() * scale;
        let back = log_so3(&exp_so3(&phi));
        prop_assert!((back - phi).abs().max() < 1e-7, "{} vs {}", back, phi);
    }

    #[test]
    fn left_jacobian_inverse_is_the_log_derivative(
        w in proptest::array::uniform3(-1.0f64..1.0),
        om in proptest::array::uniform3(-1.0f64..1.0),
    ) {
        let phi = Vector3::from(w) * 1.5;
        let om = Vector3::from(om);
        let r = exp_so3(&phi);
        let plus = log_so3(&(exp_so3(&(om * H)) * r));
        let minus = log_so3(&(exp_so3(&(-om * H)) * r));
        let fd = (plus - minus) / (2.0 * H);
        prop_assert!((left_jacobian_inverse(&phi) * om - fd).abs().max() < 1e-6);
    }
}

#[test]
fn reference_start_pose_matches_the_scenario() {
    // REFERENCE_SCENARIO.md: from q0 and eta0 = 0 the end effector starts at
    // [0.638, -0.109, 0.798] m with roll/pitch/yaw (0, 0, -90 deg).
    let sys = kinematics::fixtures::reference_system();
    let q0 = [0.0, -1.2, 1.6, -0.4, 1.5708, 0.0];
    let eta = sys.ee_eta(&Transform::identity(), &q0);
    let expected = [0.638, -0.109, 0.798];
    for i in 0..3 {
        assert!((eta[i] - expected[i]).abs() < 5e-4, "axis {i}: {}", eta[i]);
    }
    let deg = eta.fixed_rows::<3>(3).map(f64::to_degrees);
    assert!(deg[0].abs() < 0.1 && deg[1].abs() < 0.1, "{deg}");
    assert!((deg[2] + 90.0).abs() < 0.1, "{deg}");
}

#[test]
fn discrete_model_predicts_one_step() {
    // x_{k+1} = x_k + B u_k to first order: the error after a small step is O(dT^2).
    let sys = kinematics::fixtures::reference_system();
    let veh = transform_from_eta(&Vector6::new(0.1, -0.2, 0.3, 0.1, -0.2, 0.5));
    let q = [0.0, -1.2, 1.6, -0.4, 1.5708, 0.0];
    let qdot = [0.3, -0.2, 0.1, 0.4, -0.5, 0.2];
    let nu = Vector6::new(0.1, -0.05, 0.2, 0.05, -0.1, 0.02);
    for dt in [1e-2, 1e-3] {
        let s = sys.ee_state(&veh, &q);
        let b = s.discrete_model(dt);
        let mut u = nalgebra::SVector::<f64, 12>::zeros();
        for i in 0..6 {
            u[i] = qdot[i];
            u[6 + i] = nu[i];
        }
        let dx = b * u;
        let mut q1 = q;
        for i in 0..6 {
            q1[i] += dt * qdot[i];
            assert!((dx[i] - dt * qdot[i]).abs() < 1e-15);
        }
        let eta1 = sys.ee_eta(&integrate_body_velocity(&veh, &nu, dt), &q1);
        let eta0 = sys.ee_eta(&veh, &q);
        let err = (eta0 + dx.fixed_rows::<6>(6) - eta1).abs().max();
        assert!(err < 10.0 * dt * dt, "dt {dt}: {err:e}");
    }
}
