//! The recorder's integration tests, one binary: one module per theme, and the shared kit
//! `common`.

mod common;

mod budget;
mod chunks;
mod disk_full;
mod fuzz;
mod live;
mod read;
mod recover;
mod roundtrip;
