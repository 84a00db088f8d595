//! Test fixtures shared by the workspace's tests (behind the `test-fixtures` feature, which
//! only dev-dependencies enable: no production build contains this module).

use nalgebra::Vector3;

use crate::so3::rotation_from_euler;
use crate::{Arm, Auvms, DhRow, Mount, Transform};

/// The reference scenario's arm (the published UR5 table, `[a_m, alpha_rad, d_m,
/// theta_offset_rad]` per joint) and its mount (+pi/2 about body y, 0.4 m forward and 0.2 m
/// down), as configs/reference.toml gives them; the root crate's tests check that the two
/// agree.
#[allow(clippy::expect_used)]
pub fn reference_system() -> Auvms {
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
    Auvms {
        arm: Arm::new(rows).expect("the reference table is finite"),
        mount: Mount {
            body_to_base: Transform {
                rotation: rotation_from_euler(&Vector3::new(0.0, h, 0.0)),
                translation: Vector3::new(0.4, 0.0, 0.2),
            },
        },
    }
}
