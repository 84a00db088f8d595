//! The protocol's integration tests, one binary: one module per theme, and the shared
//! support (example messages, the viewers' reading of a schema).

#[path = "support/examples.rs"]
mod examples;
#[path = "support/rng.rs"]
mod rng;
#[path = "support/viewer.rs"]
mod viewer;

mod codec;
mod fuzz;
mod recorder_status;
mod viewer_schemas;
