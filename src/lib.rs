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
//! - [`ros`]: the live ROS node and its messages;
//! - [`bag`]: ROS1 bag files (format 2.0): reading, writing, `rosbag info`;
//! - [`cli`]: the command line.

pub mod bag;
pub mod battery;
pub mod bom;
pub mod cad;
pub mod cli;
pub mod config;
pub mod deploy;
pub mod doctor;
pub mod engine;
pub mod error;
pub mod flash;
pub mod kit;
pub mod perception;
pub mod provision;
pub mod recording;
pub mod remote;
pub mod ros;

pub use error::{Error, Result};
