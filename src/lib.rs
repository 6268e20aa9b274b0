//! pepper-kit: build, bring up and run the Jetson perception kit for SoftBank's Pepper robot.
//!
//! The library holds everything; the `pepper-kit` binary is a thin command line over it.
//! - [`perception`]: the perception runtime (pose detection, 3D lifting, orientation,
//!   tracking, field of view), pure stages with I/O kept at the edges;
//! - [`recording`]: offline inputs (frame folders, recorded detections);
//! - [`config`]: the runtime settings file and its defaults;
//! - [`kit`]: the kit description (components, printer, printed parts, battery);
//! - [`bom`], [`cad`], [`battery`]: the bill of materials, the printable parts, the battery budget;
//! - [`flash`]: flashing the Jetson (SD-card images, the L4T BSP in recovery mode);
//! - [`engine`]: TensorRT engines on the device (cache key, trtexec, drift check, build);
//! - [`remote`]: targets (local, SSH), sudo, facts; [`provision`]: the Jetson's provisioning steps;
//! - [`deploy`]: releases on the Jetson: upload, atomic switch, health check, rollback;
//! - [`doctor`]: checking a running kit end to end;
//! - [`ros`]: the live ROS node and its messages;
//! - [`bag`]: ROS1 bag files (format 2.0): reading, writing, `rosbag info`;
//! - [`calibrate`]: the head camera's extrinsic calibration (AprilTag, hand-eye, verdict);
//! - [`cli`]: the command line.
//!
//! The technician's parts (`kit`, `bom`, `cad`, `battery`, `flash`, `remote`, `provision`,
//! `deploy`, `doctor`, `engine`) are behind the `host` feature (on by default); the robot's binary is built
//! without it (`--no-default-features`): the perception runtime, ROS, bags and the settings.

pub mod atomic;
pub mod bag;
#[cfg(feature = "host")]
pub mod battery;
#[cfg(feature = "host")]
pub mod bom;
#[cfg(feature = "host")]
pub mod cad;
#[cfg(feature = "host")]
pub mod calibrate;
pub mod cli;
pub mod config;
#[cfg(feature = "host")]
pub mod deploy;
#[cfg(feature = "host")]
pub mod doctor;
#[cfg(feature = "host")]
pub mod engine;
pub mod error;
#[cfg(feature = "host")]
pub mod flash;
#[cfg(feature = "host")]
pub mod kit;
pub mod perception;
#[cfg(feature = "host")]
pub mod provision;
pub mod recording;
#[cfg(feature = "host")]
pub mod remote;
pub mod ros;

pub use error::{Error, Result};
