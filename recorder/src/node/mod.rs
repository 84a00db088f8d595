//! The recorder's Zenoh processes (feature `node`): `auvms record` and `auvms play`.

pub mod play;
pub mod record;
mod status;
mod writer;

pub use status::OutputFailure;
