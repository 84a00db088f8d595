//! The recorder's integration tests, one binary: one module per theme, and the shared kit
//! `common`.

mod common;
/// The fuzz tests' generator, shared with the protocol's.
#[path = "../../../protocol/tests/protocol/support/rng.rs"]
mod rng;

mod budget;
mod chunks;
mod disk_full;
mod fuzz;
mod live;
mod read;
mod recover;
mod roundtrip;
