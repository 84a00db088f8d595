//! The workspace's system tests, one binary (each test binary links the whole dependency
//! tree): one module per theme, and the shared kit `common`. The tests run as threads of one
//! process: those that measure time or run in real time take `common::serial()`.

mod common;
/// The viewers' reading of a message definition, shared with the protocol's schema tests.
#[path = "../../protocol/tests/protocol/support/viewer.rs"]
mod viewer;

mod arm_reach;
mod certs;
mod certs_defaults;
mod cli;
mod compose;
mod disk_full;
mod distributed;
mod fixtures;
mod health;
mod hostile;
mod launcher;
mod licenses;
mod limits;
mod live_view;
mod pile_task;
mod playback;
mod predict_rls;
mod recording;
mod recovery;
mod reference_figures;
mod ros2;
mod router;
mod scene;
mod secure;
mod sensing;
mod supervision;
mod topside;
mod vehicle_mavlink;
mod zenoh_configs;
