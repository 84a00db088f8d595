//! The lab: the offline tools, in-process and deterministic. The closed loop in one process
//! (`closed_loop`), the paper's Table 2 grid and the leaderboard of a recorded sea (`sweep`),
//! the figures of a recorded session (`report`), plots, benchmarks and the forecast tool.

pub mod bench;
pub mod closed_loop;
pub mod paper;
pub mod plot;
pub mod predict;
pub mod report;
pub mod sweep;
pub mod task_plot;
