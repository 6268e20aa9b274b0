//! The perception runtime: from a colour image and an aligned depth image to tracked people
//! with their torso and gaze orientation and whether the robot is in their field of view.
//!
//! ```text
//! letterbox -> model (ONNX Runtime) -> decode + NMS      Person2D (pixels)
//!   -> lift (depth, intrinsics, frames)                   Person3D (camera_link or base_link)
//!   -> orient (torso and gaze normals, yaw, quaternion)
//!   -> track (IDs, Kalman filters on position and yaw)
//!   -> fov (120 degree cone, turned away, most engaged)
//! ```
//! Each stage is a pure function or a small struct with `update`; none knows about files,
//! ROS or the terminal ([`pipeline`] ties them together for one frame).

pub mod ahead;
pub mod annotate;
pub mod camera;
pub mod decode;
pub mod depth;
pub mod fov;
pub mod frames;
pub mod head;
pub mod joints;
pub mod kalman;
pub mod keypoints;
pub mod letterbox;
pub mod lift;
pub mod model;
pub mod orient;
pub mod ortlib;
pub mod pipeline;
pub mod register;
pub mod track;

pub use keypoints::{KEYPOINT_NAMES, Kp, Person2D};
