//! The ROS message types, generated at build time (see `build.rs`) from the vendored `.msg`
//! files; each carries the MD5 sum and full definition real ROS nodes check on connection.

#![allow(clippy::all, non_snake_case, non_camel_case_types, unused_imports, dead_code)]

include!(concat!(env!("OUT_DIR"), "/ros_msgs.rs"));
