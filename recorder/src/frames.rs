//! The frames a recording derives from each vehicle state (`foxglove.FrameTransform`), through
//! the scenario's kinematics: one chain from the viewer's east-north-up `map` to the end
//! effector,
//!
//! ```text
//! map -> world -> body -> arm_base -> link1 -> link2 -> ... -> link6 -> end_effector
//! ```
//!
//! `world` is the inertial frame {I} (north-east-down), `body` the vehicle {B}, `arm_base` the
//! arm's base {O} (the mount), `link<i>` frame i of the DH table (`A_i` in its parent) and
//! `end_effector` {E} (frame 6 itself: the DH table ends at the tool). Each frame is given in
//! its parent, so a viewer composes the chain; composed, it is the kinematics' forward
//! kinematics. Pure: a state and the arm in, frames out.

use std::borrow::Cow;

use protocol::{foxglove, VehicleState};

use crate::FrameTransform;

/// Frames per state: map -> world, world -> body, body -> arm base, six links, link6 -> end
/// effector.
pub const FRAMES_PER_STATE: usize = 10;

/// A rotation as a Foxglove quaternion.
pub fn quaternion_of(r: &nalgebra::Matrix3<f64>) -> foxglove::Quaternion {
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(
        &nalgebra::Rotation3::from_matrix_unchecked(*r),
    );
    foxglove::Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

/// A translation as a Foxglove vector.
pub fn vector_of(v: &nalgebra::Vector3<f64>) -> foxglove::Vector3 {
    foxglove::Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

/// A transform as a Foxglove pose (the child frame's origin and orientation in the parent).
pub fn pose_of(t: &kinematics::Transform) -> foxglove::Pose {
    foxglove::Pose {
        position: vector_of(&t.translation),
        orientation: quaternion_of(&t.rotation),
    }
}

fn frame(
    stamp_ns: u64,
    parent: &'static str,
    child: &'static str,
    t: &kinematics::Transform,
) -> FrameTransform {
    FrameTransform {
        timestamp: foxglove::Time::from_ns(stamp_ns),
        parent_frame_id: Cow::Borrowed(parent),
        child_frame_id: Cow::Borrowed(child),
        translation: vector_of(&t.translation),
        rotation: quaternion_of(&t.rotation),
    }
}

/// The inertial frame (north-east-down) in an east-north-up one: `x_enu = y_ned`,
/// `y_enu = x_ned`, `z_enu = -z_ned` (a proper rotation: the half turn about the axis
/// `(1, 1, 0) / sqrt 2`).
fn ned_in_enu(stamp_ns: u64) -> FrameTransform {
    FrameTransform {
        timestamp: foxglove::Time::from_ns(stamp_ns),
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
    }
}

/// The frames of one vehicle state, each in its parent (the chain of the module's rustdoc), in
/// chain order from `map` to `end_effector`.
pub fn frames_of(
    system: &kinematics::Auvms,
    s: &VehicleState,
) -> [FrameTransform; FRAMES_PER_STATE] {
    let stamp = s.header.stamp_ns;
    let body = kinematics::Transform::from_arrays(&s.vehicle_position_m, &s.vehicle_rotation);
    let links = system.arm.link_transforms(&s.q_rad);
    let mut parent = foxglove::FRAME_ARM_BASE;
    let link_frames: [FrameTransform; 6] = std::array::from_fn(|i| {
        let f = frame(stamp, parent, foxglove::FRAME_LINKS[i], &links[i]);
        parent = foxglove::FRAME_LINKS[i];
        f
    });
    let [l1, l2, l3, l4, l5, l6] = link_frames;
    [
        ned_in_enu(stamp),
        frame(stamp, foxglove::FRAME_WORLD, foxglove::FRAME_BODY, &body),
        frame(
            stamp,
            foxglove::FRAME_BODY,
            foxglove::FRAME_ARM_BASE,
            &system.mount.body_to_base,
        ),
        l1,
        l2,
        l3,
        l4,
        l5,
        l6,
        frame(
            stamp,
            foxglove::FRAME_LINKS[5],
            foxglove::FRAME_EE,
            &kinematics::Transform::identity(),
        ),
    ]
}

#[cfg(test)]
pub(crate) mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::{Quaternion, UnitQuaternion, Vector3};

    /// The reference scenario's arm and mount, the fixture the workspace's tests share.
    pub(crate) use kinematics::fixtures::reference_system;

    /// A state at pose `eta` with joint angles `q`, stamped 1.500000123 s.
    pub(crate) fn state(eta: [f64; 6], q: [f64; 6]) -> VehicleState {
        let body = kinematics::transform_from_eta(&eta.into());
        let r = body.rotation;
        VehicleState {
            header: protocol::Header {
                schema: protocol::SCHEMA_VERSION,
                k: 3,
                stamp_ns: 1_500_000_123,
                source: "sim".into(),
                incarnation: 1,
                seq: 3,
            },
            t_secs: 0.15,
            q_rad: q,
            vehicle_position_m: body.translation.into(),
            vehicle_rotation: std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)])),
            vehicle_eta: eta,
            arm_stopped: false,
        }
    }

    pub(crate) fn transform_of(f: &FrameTransform) -> kinematics::Transform {
        let q = &f.rotation;
        kinematics::Transform {
            rotation: UnitQuaternion::from_quaternion(Quaternion::new(q.w, q.x, q.y, q.z))
                .to_rotation_matrix()
                .into_inner(),
            translation: Vector3::new(f.translation.x, f.translation.y, f.translation.z),
        }
    }

    /// The pose of `child` in `world`, composed up the chain of parents.
    pub(crate) fn in_world(frames: &[FrameTransform], child: &str) -> kinematics::Transform {
        let mut t = kinematics::Transform::identity();
        let mut at = child.to_string();
        while at != foxglove::FRAME_WORLD {
            let f = frames
                .iter()
                .find(|f| f.child_frame_id == at.as_str())
                .unwrap_or_else(|| panic!("no frame {at}"));
            t = transform_of(f).compose(&t);
            at = f.parent_frame_id.to_string();
        }
        t
    }

    /// A small deterministic generator (xorshift), uniform in [-1, 1).
    pub(crate) fn uniform(seed: &mut u64) -> f64 {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        (*seed >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    #[test]
    fn the_chain_of_frames_composes_to_the_forward_kinematics() {
        let system = reference_system();
        let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
        for case in 0..200 {
            let (eta, q) = if case == 0 {
                (
                    [0.3, -0.2, 1.5, 0.1, -0.05, 0.7],
                    [0.1, -0.4, 0.8, 0.2, 0.3, -0.1],
                )
            } else {
                let mut r = |scale: f64| scale * uniform(&mut seed);
                (
                    [r(50.0), r(50.0), r(20.0), r(3.1), r(1.5), r(3.1)],
                    std::array::from_fn(|_| r(std::f64::consts::PI)),
                )
            };
            let s = state(eta, q);
            let frames = frames_of(&system, &s);
            assert!(frames.len() >= 9);
            // Every frame has one parent: map, world, or a frame of the list before it.
            for (i, f) in frames.iter().enumerate() {
                let known = f.parent_frame_id == foxglove::FRAME_MAP
                    || f.parent_frame_id == foxglove::FRAME_WORLD
                    || frames[..i]
                        .iter()
                        .any(|p| p.child_frame_id == f.parent_frame_id);
                assert!(known, "{}'s parent {}", f.child_frame_id, f.parent_frame_id);
                assert_eq!(f.timestamp, foxglove::Time::from_ns(1_500_000_123));
                let q = &f.rotation;
                let norm = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w;
                assert!((norm - 1.0).abs() < 1e-12);
            }
            let body =
                kinematics::Transform::from_arrays(&s.vehicle_position_m, &s.vehicle_rotation);
            let fk = system.ee_transform(&body, &q);
            let ee = in_world(&frames, foxglove::FRAME_EE);
            assert!(
                (ee.translation - fk.translation).abs().max() < 1e-9,
                "case {case}"
            );
            assert!(
                (ee.rotation - fk.rotation).abs().max() < 1e-9,
                "case {case}"
            );
            let b = in_world(&frames, foxglove::FRAME_BODY);
            assert!((b.rotation - body.rotation).abs().max() < 1e-12);
            assert!((b.translation - body.translation).abs().max() < 1e-12);
            // Each link frame is the product of the links before it.
            let mut t = body.compose(&system.mount.body_to_base);
            for (i, a) in system.arm.link_transforms(&q).iter().enumerate() {
                t = t.compose(a);
                let l = in_world(&frames, foxglove::FRAME_LINKS[i]);
                assert!((l.translation - t.translation).abs().max() < 1e-9);
            }
        }
    }

    #[test]
    fn map_is_east_north_up() {
        let frames = frames_of(&reference_system(), &state([0.0; 6], [0.0; 6]));
        let enu = &frames[0];
        assert_eq!(
            (enu.parent_frame_id.as_ref(), enu.child_frame_id.as_ref()),
            ("map", "world")
        );
        // North is the viewer's +y, east its +x, down its -z.
        let m = transform_of(enu).rotation;
        assert!((m * Vector3::x() - Vector3::y()).norm() < 1e-12);
        assert!((m * Vector3::y() - Vector3::x()).norm() < 1e-12);
        assert!((m * Vector3::z() + Vector3::z()).norm() < 1e-12);
    }
}
