//! The launcher: `up` starts every component as its own process and watches the run; `ps`
//! lists the live components; `switch` changes the planner's predictor.

pub mod ps;
pub mod recorder_watch;
pub mod restart;
pub mod stall;
pub mod switch;
pub mod up;

pub use ps::ps;
pub use switch::switch;
