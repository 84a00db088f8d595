//! A vehicle's motion as mavros publishes it, in auvms's frames: `/mavros/local_position/pose`
//! (geometry_msgs/PoseStamped, `base_link` forward-left-up in `map` east-north-up) and
//! `/mavros/local_position/velocity_body` (geometry_msgs/TwistStamped, in `base_link`). mavros
//! makes both from ArduSub's LOCAL_POSITION_NED and ATTITUDE; this turns them back into the
//! vehicle's pose in {I} (north-east-down, body forward-starboard-down, ZYX Euler angles) and
//! its body velocity, as a vehicle source reads those messages.

use nalgebra::{Matrix3, Vector3, Vector6};

use crate::frames;
use crate::msgs::{PoseStamped, TwistStamped};

/// The vehicle's pose from a PoseStamped, in {I}.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseNed {
    /// North, east, down, m.
    pub ned_m: [f64; 3],
    /// Roll, pitch, yaw (ZYX), rad.
    pub rpy_rad: [f64; 3],
    /// The body (FRD) to {I} rotation.
    pub rotation: Matrix3<f64>,
    /// The header's stamp, ns since the epoch.
    pub stamp_ns: u64,
}

/// The pose of `base_link` in `map` as the vehicle's pose in {I} (`None`: not finite, or a
/// zero quaternion).
pub fn pose_ned(p: &PoseStamped) -> Option<PoseNed> {
    let rotation = frames::rotation_of(p.pose.rotation)?;
    if !p.pose.translation.iter().all(|x| x.is_finite()) {
        return None;
    }
    let in_map = kinematics::Transform {
        rotation,
        translation: Vector3::from(p.pose.translation),
    };
    let t = frames::vehicle_from_map(&in_map);
    let eta = kinematics::eta_from_transform(&t);
    Some(PoseNed {
        ned_m: [eta[0], eta[1], eta[2]],
        rpy_rad: [eta[3], eta[4], eta[5]],
        rotation: t.rotation,
        stamp_ns: p.header.stamp.to_ns(),
    })
}

/// The body velocity `[u v w]`, `[p q r]` (FRD) of a `base_link` twist (`None`: not finite).
pub fn body_twist_frd(t: &TwistStamped) -> Option<([f64; 3], [f64; 3])> {
    let v = Vector6::new(
        t.twist.linear[0],
        t.twist.linear[1],
        t.twist.linear[2],
        t.twist.angular[0],
        t.twist.angular[1],
        t.twist.angular[2],
    );
    if !v.iter().all(|x| x.is_finite()) {
        return None;
    }
    Some((
        frames::body_velocity_frd(t.twist.linear),
        frames::body_velocity_frd(t.twist.angular),
    ))
}

/// A stamp (ns since the epoch) as a MAVLink `time_boot_ms`: ms, wrapping at 2^32 as that
/// counter does (a vehicle source maps it onto its own clock and unwraps it).
pub fn boot_ms(stamp_ns: u64) -> u32 {
    ((stamp_ns / 1_000_000) & u64::from(u32::MAX)) as u32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{Header, Time, Transform, Twist};

    #[test]
    fn a_pose_and_twist_written_from_ned_come_back_as_they_were() {
        // A vehicle at (n, e, d) = (1, 2, 3), rolled, pitched and yawed, moving forward,
        // to starboard and down, turning.
        let eta = Vector6::new(1.0, 2.0, 3.0, 0.1, -0.2, 0.3);
        let body = kinematics::transform_from_eta(&eta);
        let in_map = frames::vehicle_in_map(&body);
        let p = PoseStamped {
            header: Header {
                stamp: Time::from_ns(5_000_000_123),
                frame_id: "map".into(),
            },
            pose: Transform {
                translation: [
                    in_map.translation.x,
                    in_map.translation.y,
                    in_map.translation.z,
                ],
                rotation: frames::quaternion(&in_map.rotation),
            },
        };
        // ENU: east 2, north 1, up -3.
        assert_eq!(p.pose.translation, [2.0, 1.0, -3.0]);
        let got = pose_ned(&p).unwrap();
        for i in 0..3 {
            assert!((got.ned_m[i] - eta[i]).abs() < 1e-12);
            assert!((got.rpy_rad[i] - eta[i + 3]).abs() < 1e-12, "{got:?}");
        }
        assert!((got.rotation - body.rotation).norm() < 1e-12);
        assert_eq!(got.stamp_ns, 5_000_000_123);

        let nu = [0.5, 0.25, -0.125, 0.01, 0.02, -0.03];
        let t = TwistStamped {
            header: p.header.clone(),
            twist: Twist {
                linear: frames::body_velocity_flu([nu[0], nu[1], nu[2]]),
                angular: frames::body_velocity_flu([nu[3], nu[4], nu[5]]),
            },
        };
        // FLU: the starboard and down components change sign.
        assert_eq!(t.twist.linear, [0.5, -0.25, 0.125]);
        let (v, w) = body_twist_frd(&t).unwrap();
        assert_eq!(v, [nu[0], nu[1], nu[2]]);
        assert_eq!(w, [nu[3], nu[4], nu[5]]);
    }

    #[test]
    fn what_is_not_finite_or_not_a_rotation_is_refused() {
        let mut p = PoseStamped {
            header: Header::default(),
            pose: Transform {
                translation: [0.0; 3],
                rotation: [0.0; 4],
            },
        };
        assert!(pose_ned(&p).is_none());
        p.pose.rotation = [0.0, 0.0, 0.0, 1.0];
        p.pose.translation[1] = f64::NAN;
        assert!(pose_ned(&p).is_none());
        let mut t = TwistStamped::default();
        t.twist.angular[2] = f64::INFINITY;
        assert!(body_twist_frd(&t).is_none());
    }

    #[test]
    fn stamps_become_boot_milliseconds_that_wrap_like_mavlinks() {
        assert_eq!(boot_ms(1_999_999), 1);
        assert_eq!(boot_ms((1u64 << 32) * 1_000_000 + 7_000_000), 7);
    }
}
