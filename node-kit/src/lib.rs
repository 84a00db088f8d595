//! The auvms process kit: what every component's Zenoh process shares. Each component crate's
//! `node` module (behind its `node` feature) is a thin shell over its pure core and this kit.

mod args;
mod clock;
mod inbox;
pub mod log;
pub mod priority;
mod publish;
pub mod rt;
pub mod secure;
mod session;

pub use args::{CommonArgs, Mode, DEFAULT_ENDPOINT};
pub use clock::{epoch_ns, Clock, ClockKind, Pacing};
pub use inbox::{drop_message, Inbox, RateLimit};
pub use publish::{control_publisher, data_publisher, publish, put, Source};
pub use secure::DEFAULT_SECURE_ENDPOINT;
pub use session::{
    block_on, cap_zenoh_threads, die_with_parent, open_session, runtime, shutdown_signal,
    with_session, POLL, ZENOH_RUNTIME,
};
