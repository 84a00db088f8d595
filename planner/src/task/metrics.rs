//! The task's metrics, over the path only (the steps whose reference is in [`Phase::Path`]):
//! the tool point's distance from its reference, the stand-off error, the tool axis's angle
//! from its reference, the patch's coverage, the path's time, and the smallest joint-limit
//! margin and manipulability. ARCHITECTURE.md defines each so that anyone can recompute it.

use kinematics::{Transform, JOINTS};
use nalgebra::Vector3;

use super::{CleaningSettings, Phase, PileGeometry, RefPose};

/// Side of a coverage cell, m.
pub const CELL_M: f64 = 0.005;

/// The patch unrolled (arc length on the surface x height) in [`CELL_M`] cells, the cells
/// whose centres lie inside the patch, and which of them the jet cleaned.
#[derive(Debug, Clone, PartialEq)]
pub struct CoverageGrid {
    /// Cell centres `(arc m, height m)` inside the patch.
    centres: Vec<(f64, f64)>,
    /// For each cell, the stand-off error (mm, signed: positive too far) of the first
    /// segment that cleaned it.
    cleaned: Vec<Option<f64>>,
}

impl CoverageGrid {
    /// The grid of `geometry`'s patch.
    pub fn new(geometry: &PileGeometry) -> Self {
        let width = geometry.pile_radius_m * geometry.patch_arc_rad;
        let height = geometry.patch_height_m;
        let cols = (width / CELL_M).ceil() as usize;
        let rows = (height / CELL_M).ceil() as usize;
        let mut centres = Vec::with_capacity(cols * rows);
        for r in 0..rows {
            for c in 0..cols {
                let s = -width / 2.0 + (c as f64 + 0.5) * CELL_M;
                let h = -height / 2.0 + (r as f64 + 0.5) * CELL_M;
                if s.abs() <= width / 2.0 && h.abs() <= height / 2.0 {
                    centres.push((s, h));
                }
            }
        }
        let cleaned = vec![None; centres.len()];
        Self { centres, cleaned }
    }

    /// Marks every cell whose centre lies within `radius_m` of the segment `a`-`b`
    /// (unrolled coordinates, m) as cleaned, with a stand-off error for the map.
    pub fn clean_segment(&mut self, a: (f64, f64), b: (f64, f64), radius_m: f64, err_mm: f64) {
        let (lo_s, hi_s) = (a.0.min(b.0) - radius_m, a.0.max(b.0) + radius_m);
        let (lo_h, hi_h) = (a.1.min(b.1) - radius_m, a.1.max(b.1) + radius_m);
        for (i, &(s, h)) in self.centres.iter().enumerate() {
            if self.cleaned[i].is_some() || s < lo_s || s > hi_s || h < lo_h || h > hi_h {
                continue;
            }
            if distance_to_segment((s, h), a, b) <= radius_m {
                self.cleaned[i] = Some(err_mm);
            }
        }
    }

    /// The share of cells cleaned, %.
    pub fn coverage_pct(&self) -> f64 {
        if self.centres.is_empty() {
            return 0.0;
        }
        let n = self.cleaned.iter().filter(|c| c.is_some()).count();
        100.0 * n as f64 / self.centres.len() as f64
    }

    /// Every cell: its centre and, if cleaned, the stand-off error of what cleaned it.
    pub fn cells(&self) -> impl Iterator<Item = ((f64, f64), Option<f64>)> + '_ {
        self.centres
            .iter()
            .copied()
            .zip(self.cleaned.iter().copied())
    }
}

fn distance_to_segment(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p.0 - (a.0 + t * dx)).hypot(p.1 - (a.1 + t * dy))
}

/// The task's metrics of a run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TaskMetrics {
    /// Steps on the path.
    pub path_steps: usize,
    /// Mean distance of the tool point from its reference, mm.
    pub track_pos_mean_mm: f64,
    /// 95th percentile of that distance, mm.
    pub track_pos_p95_mm: f64,
    /// Mean absolute error of the tool point's distance from the surface, mm.
    pub standoff_err_mean_mm: f64,
    /// Mean angle between the tool axis and its reference, deg.
    pub tool_angle_err_mean_deg: f64,
    /// Share of the patch's cells cleaned, %.
    pub coverage_pct: f64,
    /// Time on the path, s.
    pub task_time_s: f64,
    /// Smallest distance of any joint from its nearer limit on the path, rad.
    pub min_joint_margin_rad: f64,
    /// Smallest manipulability of the arm on the path (`|det J|`).
    pub min_manipulability: f64,
}

/// One step of the path, as scored.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TaskStep {
    /// The control step.
    pub k: u64,
    /// The tool point's distance from its reference, mm.
    pub track_mm: f64,
    /// The stand-off error, mm (positive: too far from the surface).
    pub standoff_err_mm: f64,
    /// The tool axis's angle from its reference, deg.
    pub angle_deg: f64,
}

/// One step's sample at the tool: whether it may clean, and where it hits the surface.
#[derive(Debug, Clone, Copy)]
struct ToolSample {
    good: bool,
    hit: Option<(f64, f64)>,
    standoff_err_mm: f64,
}

/// The task's metrics, accumulated step by step.
#[derive(Debug, Clone)]
pub struct TaskScore {
    geometry: PileGeometry,
    cleaning: CleaningSettings,
    dt_secs: f64,
    q_min_rad: [f64; JOINTS],
    q_max_rad: [f64; JOINTS],
    grid: CoverageGrid,
    track_mm: Vec<f64>,
    steps: Vec<TaskStep>,
    standoff_sum_mm: f64,
    angle_sum_deg: f64,
    min_margin_rad: f64,
    min_manipulability: f64,
    last: Option<ToolSample>,
}

impl TaskScore {
    /// A score of the task over `geometry`, with the joint limits the margin is taken to.
    pub fn new(
        geometry: &PileGeometry,
        cleaning: CleaningSettings,
        dt_secs: f64,
        q_min_rad: [f64; JOINTS],
        q_max_rad: [f64; JOINTS],
    ) -> Self {
        Self {
            grid: CoverageGrid::new(geometry),
            geometry: geometry.clone(),
            cleaning,
            dt_secs,
            q_min_rad,
            q_max_rad,
            track_mm: Vec::new(),
            steps: Vec::new(),
            standoff_sum_mm: 0.0,
            angle_sum_deg: 0.0,
            min_margin_rad: f64::INFINITY,
            min_manipulability: f64::INFINITY,
            last: None,
        }
    }

    /// Records step k: its reference, the end effector's true pose, the joints and the arm's
    /// manipulability there. Steps off the path are ignored.
    pub fn record(
        &mut self,
        k: u64,
        reference: &RefPose,
        ee: &Transform,
        q_rad: &[f64; JOINTS],
        manipulability: f64,
    ) {
        if reference.phase != Phase::Path {
            self.last = None;
            return;
        }
        let g = &self.geometry;
        let p = ee.translation;
        let u: Vector3<f64> = g.tool_axis.direction(&ee.rotation);
        self.track_mm.push((p - reference.position).norm() * 1000.0);
        let standoff_err_mm = (g.radius_of(&p) - g.pile_radius_m - g.standoff_m) * 1000.0;
        let angle_deg = u.angle(&reference.axis).to_degrees();
        self.standoff_sum_mm += standoff_err_mm.abs();
        self.angle_sum_deg += angle_deg;
        self.steps.push(TaskStep {
            k,
            track_mm: self.track_mm.last().copied().unwrap_or(0.0),
            standoff_err_mm,
            angle_deg,
        });
        for i in 0..JOINTS {
            let margin = (q_rad[i] - self.q_min_rad[i]).min(self.q_max_rad[i] - q_rad[i]);
            self.min_margin_rad = self.min_margin_rad.min(margin);
        }
        self.min_manipulability = self.min_manipulability.min(manipulability);
        let sample = ToolSample {
            good: standoff_err_mm.abs() <= self.cleaning.standoff_tol_m * 1000.0
                && angle_deg <= self.cleaning.angle_tol_deg,
            hit: g.hit_point(&p, &u).map(|h| g.unrolled(&h)),
            standoff_err_mm,
        };
        if let Some(prev) = self.last {
            if let (true, true, Some(a), Some(b)) = (prev.good, sample.good, prev.hit, sample.hit) {
                let err = if prev.standoff_err_mm.abs() > sample.standoff_err_mm.abs() {
                    prev.standoff_err_mm
                } else {
                    sample.standoff_err_mm
                };
                self.grid
                    .clean_segment(a, b, self.cleaning.jet_radius_m, err);
            }
        }
        self.last = Some(sample);
    }

    /// A step is missing: the next step starts no segment from the last.
    pub fn gap(&mut self) {
        self.last = None;
    }

    /// The path's steps scored so far, in order.
    pub fn steps(&self) -> &[TaskStep] {
        &self.steps
    }

    /// The coverage map so far.
    pub fn grid(&self) -> &CoverageGrid {
        &self.grid
    }

    /// The metrics so far (zeros and infinities before any step on the path).
    pub fn finish(&self) -> TaskMetrics {
        let n = self.track_mm.len();
        let mean = |sum: f64| if n > 0 { sum / n as f64 } else { 0.0 };
        let mut sorted = self.track_mm.clone();
        sorted.sort_by(f64::total_cmp);
        let p95 = if n > 0 {
            // Nearest rank.
            sorted[((0.95 * n as f64).ceil() as usize).clamp(1, n) - 1]
        } else {
            0.0
        };
        TaskMetrics {
            path_steps: n,
            track_pos_mean_mm: mean(self.track_mm.iter().sum()),
            track_pos_p95_mm: p95,
            standoff_err_mean_mm: mean(self.standoff_sum_mm),
            tool_angle_err_mean_deg: mean(self.angle_sum_deg),
            coverage_pct: self.grid.coverage_pct(),
            task_time_s: n as f64 * self.dt_secs,
            min_joint_margin_rad: self.min_margin_rad,
            min_manipulability: self.min_manipulability,
        }
    }
}
