//! The raster over the patch, on the stand-off surface (a cylinder of radius pile radius plus
//! stand-off): horizontal lanes `lane_spacing_m` apart at heights `-H/2 + s/2 + i s` from the
//! patch's centre, each run along the whole arc in alternating directions, joined by vertical
//! moves. Parametrised by arc length along the path.

use nalgebra::Vector3;

use super::{PileGeometry, RasterSettings};
use crate::PlannerError;

/// One piece of the path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Piece {
    /// A lane: at height z (down), from one azimuth to another, rad.
    Lane {
        /// z in {I}, m.
        z_m: f64,
        /// Azimuth at the start, rad.
        from_rad: f64,
        /// Azimuth at the end, rad.
        to_rad: f64,
    },
    /// A lane change: at an azimuth, from one z to another, m.
    Change {
        /// The azimuth, rad.
        azimuth_rad: f64,
        /// z at the start, m.
        from_m: f64,
        /// z at the end, m.
        to_m: f64,
    },
}

/// The whole path.
#[derive(Debug, Clone, PartialEq)]
pub struct RasterPath {
    geometry: PileGeometry,
    pieces: Vec<Piece>,
    /// The length at the end of each piece, m.
    ends_m: Vec<f64>,
}

impl RasterPath {
    /// The raster over `geometry`'s patch. Refuses a lane spacing that fits no lane.
    pub fn new(geometry: &PileGeometry, raster: &RasterSettings) -> Result<Self, PlannerError> {
        let (h, s) = (geometry.patch_height_m, raster.lane_spacing_m);
        let lanes = ((h / s) + 1e-9).floor() as usize;
        if lanes == 0 {
            return Err(PlannerError::Invalid {
                field: "task.lane_spacing_m".into(),
                message: format!("{s} m fits no lane in a patch {h} m high: at most the height"),
            });
        }
        let half_arc = geometry.patch_arc_rad / 2.0;
        let (a0, a1) = (
            geometry.patch_azimuth_rad - half_arc,
            geometry.patch_azimuth_rad + half_arc,
        );
        let z_of = |i: usize| geometry.patch_centre_z_m - (-h / 2.0 + s / 2.0 + i as f64 * s);
        let mut pieces = Vec::with_capacity(2 * lanes);
        for i in 0..lanes {
            let (from_rad, to_rad) = if i % 2 == 0 { (a0, a1) } else { (a1, a0) };
            if i > 0 {
                pieces.push(Piece::Change {
                    azimuth_rad: from_rad,
                    from_m: z_of(i - 1),
                    to_m: z_of(i),
                });
            }
            pieces.push(Piece::Lane {
                z_m: z_of(i),
                from_rad,
                to_rad,
            });
        }
        let r = geometry.pile_radius_m + geometry.standoff_m;
        let mut total = 0.0;
        let ends_m = pieces
            .iter()
            .map(|p| {
                total += match *p {
                    Piece::Lane {
                        from_rad, to_rad, ..
                    } => r * (to_rad - from_rad).abs(),
                    Piece::Change { from_m, to_m, .. } => (to_m - from_m).abs(),
                };
                total
            })
            .collect();
        Ok(Self {
            geometry: geometry.clone(),
            pieces,
            ends_m,
        })
    }

    /// The geometry the path is over.
    pub fn geometry(&self) -> &PileGeometry {
        &self.geometry
    }

    /// The pieces, in order.
    pub fn pieces(&self) -> &[Piece] {
        &self.pieces
    }

    /// The path's length, m.
    pub fn length_m(&self) -> f64 {
        self.ends_m.last().copied().unwrap_or(0.0)
    }

    /// The number of lanes.
    pub fn lanes(&self) -> usize {
        self.pieces
            .iter()
            .filter(|p| matches!(p, Piece::Lane { .. }))
            .count()
    }

    /// The point at arc length `s_m` along the path (clamped to its ends) and its azimuth.
    pub fn at(&self, s_m: f64) -> (Vector3<f64>, f64) {
        let s_m = s_m.clamp(0.0, self.length_m());
        let i = self
            .ends_m
            .iter()
            .position(|&e| s_m <= e)
            .unwrap_or(self.pieces.len() - 1);
        let start = if i == 0 { 0.0 } else { self.ends_m[i - 1] };
        let len = self.ends_m[i] - start;
        let f = if len > 0.0 { (s_m - start) / len } else { 1.0 };
        let (azimuth, z) = match self.pieces[i] {
            Piece::Lane {
                z_m,
                from_rad,
                to_rad,
            } => (from_rad + f * (to_rad - from_rad), z_m),
            Piece::Change {
                azimuth_rad,
                from_m,
                to_m,
            } => (azimuth_rad, from_m + f * (to_m - from_m)),
        };
        (self.geometry.standoff_point(azimuth, z), azimuth)
    }
}
