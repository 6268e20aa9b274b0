//! `pepper-kit deploy`: a release bundle (binary, model, settings, unit) installed on the Jetson
//! into its own versioned folder, switched to atomically, health-checked through the runtime's
//! status file, and rolled back when unhealthy.
//!
//! - [`arch`]: the binary's ELF machine against the device's `uname -m`;
//! - [`elf`]: what a built binary needs to start (its architecture and glibc symbol versions);
//! - [`bundle`]: what is deployed, its SHA-256 manifest, the release name and `release.json`;
//! - [`layout`]: the device's folders and the pure decisions on them (which releases to prune);
//! - [`health`]: judging the service state and the status file (pure);
//! - [`device`]: the steps over SSH: preflight, upload, switch, restart, health poll, rollback.

pub mod arch;
pub mod bundle;
pub mod device;
pub mod elf;
pub mod health;
pub mod layout;
pub mod lock;
