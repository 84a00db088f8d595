//! The frames a recording derives from each vehicle state (`foxglove.FrameTransform`): the
//! vehicle body and the end effector in the inertial frame (north-east-down), through the
//! scenario's kinematics, and that frame in an east-north-up one for viewers whose up is +z.
//! Pure: a state and the arm in, frames out.

use protocol::{foxglove, VehicleState};

use crate::FrameTransform;

/// The frames of one vehicle state: the body and the end effector in the inertial frame
/// (north-east-down), and that frame in an east-north-up one for viewers whose up is +z.
pub fn frames_of(system: &kinematics::Auvms, s: &VehicleState) -> [FrameTransform; 3] {
    let body = kinematics::Transform::from_arrays(&s.vehicle_position_m, &s.vehicle_rotation);
    let ee = system.ee_transform(&body, &s.q_rad);
    let frame = |child: &'static str, t: &kinematics::Transform| {
        let q = nalgebra::UnitQuaternion::from_rotation_matrix(
            &nalgebra::Rotation3::from_matrix_unchecked(t.rotation),
        );
        FrameTransform {
            timestamp: foxglove::Time::from_ns(s.header.stamp_ns),
            parent_frame_id: foxglove::FRAME_WORLD.into(),
            child_frame_id: child.into(),
            translation: foxglove::Vector3 {
                x: t.translation.x,
                y: t.translation.y,
                z: t.translation.z,
            },
            rotation: foxglove::Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        }
    };
    // NED in ENU: x_enu = y_ned, y_enu = x_ned, z_enu = -z_ned (a proper rotation: the
    // half turn about the axis (1, 1, 0) / sqrt 2).
    let ned_in_enu = FrameTransform {
        timestamp: foxglove::Time::from_ns(s.header.stamp_ns),
        parent_frame_id: foxglove::FRAME_MAP.into(),
        child_frame_id: foxglove::FRAME_WORLD.into(),
        translation: foxglove::Vector3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        },
        rotation: foxglove::Quaternion {
            x: std::f64::consts::FRAC_1_SQRT_2,
            y: std::f64::consts::FRAC_1_SQRT_2,
            z: 0.0,
            w: 0.0,
        },
    };
    [
        ned_in_enu,
        frame(foxglove::FRAME_BODY, &body),
        frame(foxglove::FRAME_EE, &ee),
    ]
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::{Quaternion, UnitQuaternion, Vector3};

    /// The reference scenario's arm (the UR5 table) and mount (configs/reference.toml).
    fn reference_system() -> kinematics::Auvms {
        use kinematics::{Arm, DhRow, Mount, Transform};
        let h = std::f64::consts::FRAC_PI_2;
        let dh = [
            [0.0, h, 0.089159, 0.0],
            [-0.425, 0.0, 0.0, 0.0],
            [-0.39225, 0.0, 0.0, 0.0],
            [0.0, h, 0.10915, 0.0],
            [0.0, -h, 0.09465, 0.0],
            [0.0, 0.0, 0.0823, 0.0],
        ];
        let rows = dh.map(|r| DhRow {
            a_m: r[0],
            alpha_rad: r[1],
            d_m: r[2],
            theta_offset_rad: r[3],
        });
        kinematics::Auvms {
            arm: Arm::new(rows).unwrap(),
            mount: Mount {
                body_to_base: Transform {
                    rotation: kinematics::so3::rotation_from_euler(&nalgebra::Vector3::new(
                        0.0, h, 0.0,
                    )),
                    translation: nalgebra::Vector3::new(0.4, 0.0, 0.2),
                },
            },
        }
    }

    fn rotation(q: &foxglove::Quaternion) -> nalgebra::Matrix3<f64> {
        UnitQuaternion::from_quaternion(Quaternion::new(q.w, q.x, q.y, q.z))
            .to_rotation_matrix()
            .into_inner()
    }

    #[test]
    fn frames_put_the_body_and_end_effector_where_the_kinematics_do() {
        let system = reference_system();
        let eta = [0.3, -0.2, 1.5, 0.1, -0.05, 0.7];
        let body = kinematics::transform_from_eta(&eta.into());
        let r = body.rotation;
        let state = VehicleState {
            header: protocol::Header {
                schema: protocol::SCHEMA_VERSION,
                k: 3,
                stamp_ns: 1_500_000_123,
                source: "sim".into(),
                incarnation: 1,
                seq: 3,
            },
            t_secs: 0.15,
            q_rad: [0.1, -0.4, 0.8, 0.2, 0.3, -0.1],
            vehicle_position_m: body.translation.into(),
            vehicle_rotation: std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)])),
            vehicle_eta: eta,
            arm_stopped: false,
        };
        let [enu, b, e] = frames_of(&system, &state);
        assert_eq!(
            b.timestamp,
            foxglove::Time {
                sec: 1,
                nsec: 500_000_123
            }
        );
        assert!((rotation(&b.rotation) - r).abs().max() < 1e-12);
        let ee = system.ee_transform(&body, &state.q_rad);
        assert!((rotation(&e.rotation) - ee.rotation).abs().max() < 1e-12);
        let p = Vector3::new(e.translation.x, e.translation.y, e.translation.z);
        assert!((p - ee.translation).abs().max() < 1e-12);
        // North is the viewer's +y, east its +x, down its -z.
        let m = rotation(&enu.rotation);
        assert!((m * Vector3::x() - Vector3::y()).norm() < 1e-12);
        assert!((m * Vector3::y() - Vector3::x()).norm() < 1e-12);
        assert!((m * Vector3::z() + Vector3::z()).norm() < 1e-12);
        assert_eq!(
            (enu.parent_frame_id.as_ref(), enu.child_frame_id.as_ref()),
            ("map", "world")
        );
    }
}
