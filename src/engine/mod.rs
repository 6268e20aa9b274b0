//! TensorRT engines on the Jetson: what identifies one (the cache key of `engine.json`), how
//! trtexec is driven and read on each TensorRT version, whether a built engine still finds
//! the ONNX model's people (the drift check), and the build itself over SSH.
//!
//! - [`key`]: the cache key and the shared `engine.json` format;
//! - [`trtexec`]: trtexec's flags per TensorRT version and its performance summary (pure);
//! - [`drift`]: engine detections against the ONNX model's, with tolerances (pure);
//! - [`build`]: `model build` on a device (upload, engine cache, trtexec, checks, activation).

pub mod build;
pub mod drift;
pub mod key;
pub mod trtexec;

/// The kit's folder on the device.
pub const KIT_DIR: &str = "/opt/pepper-kit";
/// Engine sets, one folder per key (`engines/<key16>`), and the `active` link.
pub const ENGINES_DIR: &str = "/opt/pepper-kit/engines";
/// The runtime that runs on the device.
pub const DEVICE_BINARY: &str = "/opt/pepper-kit/current/bin/pepper-kit";
/// Where JetPack puts trtexec (not on PATH).
pub const TRTEXEC: &str = "/usr/src/tensorrt/bin/trtexec";
