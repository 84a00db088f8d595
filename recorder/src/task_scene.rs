//! The cleaning task as a `foxglove.SceneUpdate`, from the geometry a `task/reference`
//! carries: the pile (a cylinder about its axis), the patch's outline on its surface, the
//! raster's lanes on the stand-off surface (each arc drawn as chords), all in the world
//! frame, and the tool's axis attached to the end effector (to the stand-off's length), so
//! that a viewer sees where the jet points.

use std::borrow::Cow;

use nalgebra::Vector3;
use protocol::foxglove::{self, Color, CylinderPrimitive, Pose, SceneEntity, SceneUpdate, Time};
use protocol::TaskReference;

use crate::frames::vector_of;
use crate::scene::{rgba, segment};

/// Chords per arc drawn.
const CHORDS: usize = 12;
/// The diameter of the drawn lines, m.
const LINE_M: f64 = 0.004;

const PILE: Color = rgba(0.45, 0.45, 0.4, 0.5);
const PATCH: Color = rgba(0.1, 0.8, 0.3, 1.0);
const LANE: Color = rgba(0.2, 0.5, 0.95, 1.0);
const JET: Color = rgba(0.9, 0.2, 0.2, 1.0);

fn coloured(c: Option<CylinderPrimitive>, color: Color) -> Option<CylinderPrimitive> {
    c.map(|c| CylinderPrimitive { color, ..c })
}

/// An arc around the pile's axis at radius `r`, height `z`, between two azimuths, as chords.
fn arc(
    axis: [f64; 2],
    r: f64,
    z: f64,
    (from, to): (f64, f64),
    color: Color,
) -> impl Iterator<Item = CylinderPrimitive> {
    let point = move |a: f64| Vector3::new(axis[0] + r * a.cos(), axis[1] + r * a.sin(), z);
    (0..CHORDS).filter_map(move |i| {
        let a0 = from + (to - from) * i as f64 / CHORDS as f64;
        let a1 = from + (to - from) * (i + 1) as f64 / CHORDS as f64;
        coloured(segment(point(a0), point(a1), LINE_M), color)
    })
}

/// The task's scene, stamped `stamp_ns`.
pub fn task_scene(m: &TaskReference, stamp_ns: u64) -> SceneUpdate {
    let g = &m.geometry;
    let t = Time::from_ns(stamp_ns);
    let world =
        |id: &str| SceneEntity::attached(t, Cow::Borrowed(foxglove::FRAME_WORLD), id.into());
    let (azc, half) = (
        g.patch_azimuth_deg.to_radians(),
        g.patch_arc_deg.to_radians() / 2.0,
    );
    let span = (azc - half, azc + half);
    let (r, h, zc) = (g.pile_radius_m, g.patch_height_m, g.patch_centre_z_m);
    let mut pile = world("task-pile");
    pile.cylinders.push(CylinderPrimitive {
        pose: Pose {
            position: vector_of(&Vector3::new(g.pile_axis_m[0], g.pile_axis_m[1], zc)),
            orientation: Pose::IDENTITY.orientation,
        },
        size: foxglove::Vector3 {
            x: 2.0 * r,
            y: 2.0 * r,
            z: (4.0 * h).max(1.0),
        },
        bottom_scale: 1.0,
        top_scale: 1.0,
        color: PILE,
    });
    // The patch, just outside the surface so that it shows.
    let mut patch = world("task-patch");
    let rp = r + 0.002;
    let (top, bottom) = (zc - h / 2.0, zc + h / 2.0);
    patch
        .cylinders
        .extend(arc(g.pile_axis_m, rp, top, span, PATCH));
    patch
        .cylinders
        .extend(arc(g.pile_axis_m, rp, bottom, span, PATCH));
    for a in [span.0, span.1] {
        let p = |z: f64| {
            Vector3::new(
                g.pile_axis_m[0] + rp * a.cos(),
                g.pile_axis_m[1] + rp * a.sin(),
                z,
            )
        };
        patch
            .cylinders
            .extend(coloured(segment(p(top), p(bottom), LINE_M), PATCH));
    }
    // The lanes on the stand-off surface (heights -H/2 + s/2 + i s above the centre).
    let mut lanes = world("task-lanes");
    let s = g.lane_spacing_m;
    let count = ((h / s) + 1e-9).floor() as usize;
    for i in 0..count {
        let z = zc - (-h / 2.0 + s / 2.0 + i as f64 * s);
        lanes
            .cylinders
            .extend(arc(g.pile_axis_m, r + g.standoff_m, z, span, LANE));
    }
    let mut jet = SceneEntity::attached(t, Cow::Borrowed(foxglove::FRAME_EE), "task-jet".into());
    let mut tip = Vector3::zeros();
    tip["xyz".find(g.tool_axis.as_str()).unwrap_or(1)] = g.standoff_m;
    jet.cylinders
        .extend(coloured(segment(Vector3::zeros(), tip, 2.0 * LINE_M), JET));
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![pile, patch, lanes, jet],
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    #[test]
    fn the_scene_holds_the_pile_the_patch_the_lanes_and_the_jet() {
        let s = task_scene(&protocol::fixtures::task_reference(), 1);
        let ids: Vec<&str> = s.entities.iter().map(|e| e.id.as_str()).collect();
        assert_eq!(ids, ["task-pile", "task-patch", "task-lanes", "task-jet"]);
        let pile = &s.entities[0].cylinders[0];
        assert_eq!((pile.pose.position.x, pile.pose.position.z), (1.35, 0.4));
        assert_eq!(pile.size.x, 0.7);
        // Two arcs and two edges; five lanes of chords on the stand-off surface.
        assert_eq!(s.entities[1].cylinders.len(), 2 * CHORDS + 2);
        assert_eq!(s.entities[2].cylinders.len(), 5 * CHORDS);
        for c in &s.entities[2].cylinders {
            let p = &c.pose.position;
            let r = (p.x - 1.35).hypot(p.y - 0.1);
            // A chord's midpoint lies just inside the arc of radius 0.45.
            let half_chord_rad = std::f64::consts::PI / 6.0 / CHORDS as f64 / 2.0;
            assert!(r < 0.45 && r > 0.45 * half_chord_rad.cos() - 1e-9, "{r}");
        }
        // The jet: the end effector's y axis, the stand-off long.
        let jet = &s.entities[3].cylinders[0];
        assert_eq!(s.entities[3].frame_id, foxglove::FRAME_EE);
        assert!((jet.size.z - 0.1).abs() < 1e-12 && (jet.pose.position.y - 0.05).abs() < 1e-12);
    }
}
