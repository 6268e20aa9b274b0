//! Deploying a release to the Jetson.
//!
//! - [`elf`]: what a built binary needs to start (its architecture and glibc symbol versions),
//!   checked against the device before anything is copied.

pub mod elf;
