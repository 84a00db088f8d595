//! ROS 2 over rmw_zenoh for auvms, without a ROS installation and without anyone else's
//! bridge.
//!
//! - [`cdr`]: the CDR (little endian, XCDR1) ROS 2 serializes messages in;
//! - [`types`]: the REP 2016 descriptions of the message types used and their type hashes
//!   (RIHS01), computed, never typed in;
//! - [`msgs`]: those messages and their encodings;
//! - [`graph`]: rmw_zenoh's data keys, liveliness tokens, QoS strings, GIDs and attachments;
//! - [`binding`]: one publisher per input, by its token and GID;
//! - [`mavros`]: a vehicle's pose and body velocity as mavros publishes them, in auvms's frames;
//! - [`frames`]: auvms's NED/FRD frames in ROS's ENU/FLU (REP 103, REP 105);
//! - [`names`]: ROS's naming rules, for the names a configuration gives.
//!
//! Pure logic, no I/O; the process (`auvms ros2`) is in [`node`] (feature `node`), whose
//! frame and odometry builders are pure too.

pub mod binding;
pub mod cdr;
pub mod frames;
pub mod graph;
pub mod mavros;
pub mod msgs;
pub mod names;
pub mod types;

#[cfg(feature = "node")]
pub mod node;

#[cfg(test)]
mod tests;
