//! The arm and the hull as a `foxglove.SceneUpdate`, attached to the frames of [`crate::frames`]
//! so that it never needs updating: a viewer moves each entity with its frame.
//!
//! A DH link `A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha)` is drawn in its own frame `link<i>`, where
//! both of its segments are constant whatever the joint angle: the offset `d` along the
//! previous z axis, from the previous frame's origin `(-a, -d sin alpha, -d cos alpha)` to
//! `(-a, 0, 0)`, then the length `a` along x, from there to the origin. So one update (at the
//! first state, resent now and then for late viewers) draws the arm at every state.
//!
//! The hull is illustrative: the scenario has no hull dimensions, so it is a box of
//! [`HULL_SIZE_M`] about the body origin.

use std::borrow::Cow;

use nalgebra::{UnitQuaternion, Vector3};
use protocol::foxglove::{
    self, Color, CubePrimitive, CylinderPrimitive, Pose, SceneEntity, SceneUpdate, SpherePrimitive,
    Time,
};

use crate::frames::{quaternion_of, vector_of};

/// The hull box drawn about the body origin (forward, starboard, down), m.
pub const HULL_SIZE_M: [f64; 3] = [0.8, 0.6, 0.3];
/// The diameter of a link's cylinders, m.
pub const LINK_DIAMETER_M: f64 = 0.06;
/// The diameter of a joint's sphere, m.
pub const JOINT_DIAMETER_M: f64 = 0.09;
/// Segments shorter than this are not drawn, m.
const MIN_SEGMENT_M: f64 = 1e-6;

const HULL: Color = Color {
    r: 0.95,
    g: 0.75,
    b: 0.1,
    a: 0.6,
};
const LINK: Color = Color {
    r: 0.6,
    g: 0.65,
    b: 0.7,
    a: 1.0,
};
const JOINT: Color = Color {
    r: 0.15,
    g: 0.35,
    b: 0.8,
    a: 1.0,
};
const TOOL: Color = Color {
    r: 0.9,
    g: 0.2,
    b: 0.2,
    a: 1.0,
};

/// A colour from its red, green, blue and alpha, 0..1.
pub const fn rgba(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

fn size(x: f64, y: f64, z: f64) -> foxglove::Vector3 {
    foxglove::Vector3 { x, y, z }
}

fn sphere(at: Vector3<f64>, diameter_m: f64, color: Color) -> SpherePrimitive {
    SpherePrimitive {
        pose: Pose {
            position: vector_of(&at),
            orientation: Pose::IDENTITY.orientation,
        },
        size: size(diameter_m, diameter_m, diameter_m),
        color,
    }
}

/// A cylinder from `from` to `to` (its axis, z, along the segment), or none if shorter than
/// [`MIN_SEGMENT_M`].
pub fn segment(from: Vector3<f64>, to: Vector3<f64>, diameter_m: f64) -> Option<CylinderPrimitive> {
    let d = to - from;
    let length = d.norm();
    if length < MIN_SEGMENT_M {
        return None;
    }
    // A cylinder is symmetric end for end: turn z onto the direction in the upper half space,
    // never by more than a quarter turn (rotation_between is defined there).
    let u = if d.z < 0.0 { -d / length } else { d / length };
    let q = UnitQuaternion::rotation_between(&Vector3::z(), &u)
        .unwrap_or_else(UnitQuaternion::identity);
    Some(CylinderPrimitive {
        pose: Pose {
            position: vector_of(&((from + to) / 2.0)),
            orientation: quaternion_of(&q.to_rotation_matrix().into_inner()),
        },
        size: size(diameter_m, diameter_m, length),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color: LINK,
    })
}

/// The two segments of DH row `row` in its own frame: the previous frame's origin, the point
/// after the offset `d`, and this frame's origin.
pub fn link_points(row: &kinematics::DhRow) -> [Vector3<f64>; 3] {
    let (sa, ca) = row.alpha_rad.sin_cos();
    [
        Vector3::new(-row.a_m, -row.d_m * sa, -row.d_m * ca),
        Vector3::new(-row.a_m, 0.0, 0.0),
        Vector3::zeros(),
    ]
}

/// The arm (a disc at its base, two cylinders and a joint per link, a sphere at the end
/// effector) and the hull, each entity attached to its frame, stamped `stamp_ns`.
pub fn arm_scene(system: &kinematics::Auvms, stamp_ns: u64) -> SceneUpdate {
    let t = Time::from_ns(stamp_ns);
    let entity =
        |frame: &'static str| SceneEntity::attached(t, Cow::Borrowed(frame), frame.to_string());
    let mut hull = entity(foxglove::FRAME_BODY);
    hull.cubes.push(CubePrimitive {
        pose: Pose::IDENTITY,
        size: size(HULL_SIZE_M[0], HULL_SIZE_M[1], HULL_SIZE_M[2]),
        color: HULL,
    });
    let mut base = entity(foxglove::FRAME_ARM_BASE);
    base.cylinders.extend(segment(
        Vector3::new(0.0, 0.0, -0.02),
        Vector3::new(0.0, 0.0, 0.02),
        2.0 * JOINT_DIAMETER_M,
    ));
    base.spheres
        .push(sphere(Vector3::zeros(), JOINT_DIAMETER_M, JOINT));
    let mut entities = vec![hull, base];
    for (i, row) in system.arm.rows().iter().enumerate() {
        let mut link = entity(foxglove::FRAME_LINKS[i]);
        let [p0, p1, p2] = link_points(row);
        link.cylinders.extend(segment(p0, p1, LINK_DIAMETER_M));
        link.cylinders.extend(segment(p1, p2, LINK_DIAMETER_M));
        // Joint i+1 turns about this frame's z axis at its origin (the last: the tool flange).
        link.spheres
            .push(sphere(Vector3::zeros(), JOINT_DIAMETER_M, JOINT));
        entities.push(link);
    }
    let mut tool = entity(foxglove::FRAME_EE);
    tool.spheres
        .push(sphere(Vector3::zeros(), 0.6 * JOINT_DIAMETER_M, TOOL));
    entities.push(tool);
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::frames::frames_of;
    use crate::frames::tests::{in_world, reference_system, state, uniform};

    /// The end points of a cylinder in its entity's frame.
    fn ends(c: &CylinderPrimitive) -> [Vector3<f64>; 2] {
        let o = &c.pose.orientation;
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(o.w, o.x, o.y, o.z));
        let centre = Vector3::new(c.pose.position.x, c.pose.position.y, c.pose.position.z);
        let half = q * Vector3::new(0.0, 0.0, c.size.z / 2.0);
        [centre - half, centre + half]
    }

    #[test]
    fn the_links_join_consecutive_frame_origins_at_any_configuration() {
        let system = reference_system();
        let scene = arm_scene(&system, 7);
        let mut seed = 42_u64;
        for _ in 0..100 {
            let q: [f64; 6] = std::array::from_fn(|_| std::f64::consts::PI * uniform(&mut seed));
            let frames = frames_of(&system, &state([1.0, 2.0, 3.0, 0.1, 0.2, 0.3], q));
            let links = system.arm.link_transforms(&q);
            for i in 0..6 {
                let frame = foxglove::FRAME_LINKS[i];
                let e = scene.entities.iter().find(|e| e.frame_id == frame).unwrap();
                assert!(e.frame_locked);
                let to_world = in_world(&frames, frame);
                let parent = if i == 0 {
                    foxglove::FRAME_ARM_BASE
                } else {
                    foxglove::FRAME_LINKS[i - 1]
                };
                let parent_world = in_world(&frames, parent);
                let origin = parent_world.translation;
                // The point after the offset d: the previous origin plus d along its z axis.
                let mid = origin
                    + parent_world.rotation * Vector3::new(0.0, 0.0, system.arm.rows()[i].d_m);
                let end = parent_world.compose(&links[i]).translation;
                let world = |p: Vector3<f64>| to_world.rotation * p + to_world.translation;
                let mut points: Vec<[Vector3<f64>; 2]> =
                    e.cylinders.iter().map(|c| ends(c).map(world)).collect();
                // Drawn segments cover origin -> mid -> end (either way round), and no others.
                let expected: Vec<[Vector3<f64>; 2]> = [[origin, mid], [mid, end]]
                    .into_iter()
                    .filter(|[a, b]| (b - a).norm() >= MIN_SEGMENT_M)
                    .collect();
                assert_eq!(points.len(), expected.len(), "link {}", i + 1);
                for [a, b] in expected {
                    let found = points.iter().position(|[x, y]| {
                        ((x - a).norm() < 1e-9 && (y - b).norm() < 1e-9)
                            || ((x - b).norm() < 1e-9 && (y - a).norm() < 1e-9)
                    });
                    points.remove(found.unwrap_or_else(|| panic!("link {}: {a} -> {b}", i + 1)));
                }
            }
        }
        // The hull is a box on the body, and the tool a sphere on the end effector.
        let hull = scene
            .entities
            .iter()
            .find(|e| e.frame_id == "body")
            .unwrap();
        assert_eq!(hull.cubes.len(), 1);
        assert_eq!(hull.cubes[0].size.x, HULL_SIZE_M[0]);
        assert!(scene
            .entities
            .iter()
            .any(|e| e.frame_id == "end_effector" && e.spheres.len() == 1));
        let ids: std::collections::BTreeSet<_> = scene.entities.iter().map(|e| &e.id).collect();
        assert_eq!(ids.len(), scene.entities.len(), "unique ids");
        assert_eq!(scene.entities.len(), 9);
    }
}
