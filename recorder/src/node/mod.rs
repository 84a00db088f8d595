//! The recorder's Zenoh processes (feature `node`): `auvms record` and `auvms play`; with
//! the feature `view`, `auvms view` (the live view over the Foxglove WebSocket protocol).

pub mod play;
pub mod record;
mod status;
mod writer;

pub use status::OutputFailure;
#[cfg(feature = "view")]
pub mod view;
