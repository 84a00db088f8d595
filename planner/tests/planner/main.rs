//! The planner's integration tests, one binary: one module per theme (the node's behind
//! the `node` feature).

#[cfg(feature = "node")]
mod node;
mod solvers;
