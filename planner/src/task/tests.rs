#![allow(clippy::expect_used, clippy::unwrap_used)]

use super::*;
use crate::fixtures::small_mpc;
use crate::Controller;
use kinematics::fixtures::reference_system;
use kinematics::{ToolAxis, Transform};

// The scenario's literal nominal joints (1.5708 rad is its value, not an approximation of pi/2).
#[allow(clippy::approx_constant)]
const Q0: [f64; 6] = [0.0, -1.2, 1.6, -0.4, 1.5708, 0.0];

fn nominal() -> Transform {
    reference_system().ee_transform(&Transform::identity(), &Q0)
}

fn geometry() -> PileGeometry {
    PileGeometry::placed(
        &nominal(),
        ToolAxis::Y,
        0.35,
        0.10,
        30f64.to_radians(),
        0.20,
        Placement::default(),
    )
    .expect("the default placement")
}

fn task() -> PileTask {
    PileTask {
        geometry: geometry(),
        raster: RasterSettings {
            lane_spacing_m: 0.04,
            speed_m_s: 0.05,
        },
        cleaning: CleaningSettings {
            jet_radius_m: 0.025,
            standoff_tol_m: 0.01,
            angle_tol_deg: 5.0,
        },
        free_rotation: true,
        joint_centring_weight: 0.0,
        manipulability_weight: 0.0,
        dt_secs: 0.05,
        start_step: 20,
    }
}

#[test]
fn the_default_pile_puts_the_nominal_tool_point_at_the_standoff_on_the_normal() {
    let g = geometry();
    let ee = nominal();
    let p = g.standoff_point(g.patch_azimuth_rad, g.patch_centre_z_m);
    assert!(
        (p - ee.translation).norm() < 1e-12,
        "{p} vs {}",
        ee.translation
    );
    let normal = PileGeometry::inward_normal(g.patch_azimuth_rad);
    let u = ToolAxis::Y.direction(&g.rotation_at(g.patch_azimuth_rad));
    assert!((u - normal).norm() < 1e-12);
    // The reference arm's nominal tool axis is already horizontal: the centre's reference
    // rotation is the nominal one.
    assert!((g.centre_rotation - ee.rotation).abs().max() < 1e-9);
    assert!((g.radius_of(&ee.translation) - 0.45).abs() < 1e-12);
    let hit = g
        .hit_point(&ee.translation, &u)
        .expect("the jet meets the pile");
    assert!((hit - ee.translation).norm() - 0.10 < 1e-12);
}

#[test]
fn a_tool_axis_that_cannot_point_at_a_vertical_pile_is_refused() {
    // At the nominal configuration the end effector's z axis points down.
    let e = PileGeometry::placed(
        &nominal(),
        ToolAxis::Z,
        0.35,
        0.1,
        0.5,
        0.2,
        Placement::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("task.tool_axis"), "{e}");
    let inside = Placement {
        pile_axis_m: Some([nominal().translation.x, nominal().translation.y + 0.1]),
        ..Placement::default()
    };
    let e = PileGeometry::placed(&nominal(), ToolAxis::Y, 0.35, 0.1, 0.5, 0.2, inside).unwrap_err();
    assert!(e.to_string().contains("inside the pile"), "{e}");
}

#[test]
fn the_raster_has_five_lanes_on_the_standoff_surface_and_is_continuous() {
    let t = task();
    let path = RasterPath::new(&t.geometry, &t.raster).unwrap();
    assert_eq!(path.lanes(), 5);
    let lane_m = 0.45 * 30f64.to_radians();
    assert!((path.length_m() - (5.0 * lane_m + 4.0 * 0.04)).abs() < 1e-12);
    let g = path.geometry();
    let heights: Vec<f64> = path
        .pieces()
        .iter()
        .filter_map(|p| match p {
            Piece::Lane { z_m, .. } => Some(g.patch_centre_z_m - z_m),
            Piece::Change { .. } => None,
        })
        .collect();
    for (i, h) in heights.iter().enumerate() {
        assert!(
            (h - (-0.08 + 0.04 * i as f64)).abs() < 1e-12,
            "lane {i}: {h}"
        );
    }
    let ds = 1e-3;
    let mut prev = path.at(0.0).0;
    let mut s = ds;
    while s <= path.length_m() {
        let (p, _) = path.at(s);
        assert!((g.radius_of(&p) - 0.45).abs() < 1e-12);
        assert!((p - prev).norm() <= ds * (1.0 + 1e-9), "a jump at {s} m");
        prev = p;
        s += ds;
    }
}

#[test]
fn the_reference_approaches_then_runs_the_path_at_the_speed_then_holds_its_end() {
    let t = task();
    let path = RasterPath::new(&t.geometry, &t.raster).unwrap();
    let start = nominal();
    let r = Reference::new(path.clone(), 20, start, 0.05, 0.05);
    assert_eq!(r.at(20).position, start.translation);
    assert_eq!(r.at(20).phase, Phase::Approach);
    let mut phases = vec![];
    let mut path_steps = 0;
    for k in 20..2000 {
        let (a, b) = (r.at(k), r.at(k + 1));
        assert!((b.position - a.position).norm() <= 0.05 * 0.05 * (1.0 + 1e-9));
        if phases.last() != Some(&b.phase) {
            phases.push(b.phase);
        }
        path_steps += usize::from(b.phase == Phase::Path);
    }
    assert_eq!(phases, vec![Phase::Approach, Phase::Path, Phase::Done]);
    let expected = path.length_m() / (0.05 * 0.05);
    assert!(
        (path_steps as f64 - expected).abs() <= 1.0,
        "{path_steps} vs {expected}"
    );
    let end = r.at(5000);
    assert!((end.position - path.at(path.length_m()).0).norm() < 1e-12);
}

#[test]
fn a_perfect_tool_covers_the_whole_patch_and_one_missing_lane_leaves_a_gap() {
    let t = task();
    let path = RasterPath::new(&t.geometry, &t.raster).unwrap();
    let r = Reference::new(path, 20, nominal(), 0.05, 0.05);
    let score = |skip_lane: Option<f64>| {
        let mut s = TaskScore::new(&t.geometry, t.cleaning, 0.05, [-3.2; 6], [3.2; 6]);
        for k in 0..1000 {
            let mut pose = r.at(k);
            if let Some(h) = skip_lane {
                // The jet pointed away from the pile on one lane.
                if (t.geometry.patch_centre_z_m - pose.position.z - h).abs() < 1e-9 {
                    pose.rotation = -pose.rotation;
                }
            }
            let mut truth = r.at(k);
            truth.rotation = pose.rotation;
            s.record(k, &r.at(k), &truth.transform(), &Q0, 1.0);
        }
        s.finish()
    };
    let full = score(None);
    assert_eq!(full.coverage_pct, 100.0);
    assert!(full.track_pos_mean_mm < 1e-9 && full.standoff_err_mean_mm < 1e-9);
    assert!(full.tool_angle_err_mean_deg < 1e-6);
    let gap = score(Some(0.0));
    assert!(
        gap.coverage_pct < 90.0 && gap.coverage_pct > 50.0,
        "{}",
        gap.coverage_pct
    );
    let cells = CoverageGrid::new(&t.geometry).cells().count();
    assert_eq!(cells, 37 * 40);
}

/// The arm alone (the vehicle still): the controller tracks the path within a millimetre,
/// the preview making it better than planning every step on the reference of now.
#[test]
fn in_calm_water_the_controller_tracks_the_path_within_a_millimetre() {
    let sys = reference_system();
    let mut mpc = small_mpc();
    mpc.q_nominal_rad = Q0;
    let still = Transform::identity();
    let run = |preview: bool| {
        let mut c = Controller::new(sys.clone(), mpc.clone(), nominal()).unwrap();
        c.set_task(task()).unwrap();
        c.set_preview(preview);
        let mut q = Q0;
        let mut score = TaskScore::new(
            &task().geometry,
            task().cleaning,
            0.05,
            mpc.q_min_rad,
            mpc.q_max_rad,
        );
        let forecast = vec![0.0; 18];
        for k in 0..800u64 {
            let o = c.plan(k, &q, &still, &forecast).unwrap();
            if let Some(r) = c.reference() {
                score.record(
                    k,
                    &r.at(k),
                    &sys.ee_transform(&still, &q),
                    &q,
                    sys.arm.manipulability(&q),
                );
            }
            for i in 0..6 {
                q[i] += o.qdot_rad_s[i] * 0.05;
            }
        }
        score.finish()
    };
    let with = run(true);
    let without = run(false);
    assert!(with.track_pos_mean_mm < 1.0, "{with:?}");
    assert_eq!(with.coverage_pct, 100.0, "{with:?}");
    assert!(
        with.track_pos_mean_mm < 0.5 * without.track_pos_mean_mm,
        "preview {with:?}\nnone {without:?}"
    );
}
