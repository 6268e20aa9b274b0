//! pepper-kit's integration tests, one binary, one module per area: the real ONNX Runtime with
//! the real pose model, the command line as a user runs it, the perception stages on simulated
//! RGB-D scenes, ROS1 bags against ROS's rosbag, and the kit (BOM, CAD checked by admesh and
//! prusa-slicer, battery budget).

mod aarch64;
mod bag;
mod bag_perceive;
mod battery;
mod bom;
mod cad;
mod calibrate;
mod calibrate_live;
mod catkin;
mod common;
mod deploy;
mod detect;
mod doctor;
mod flash;
mod head_motion;
mod jetson_sim;
mod kit;
mod model_build;
mod pepper_sim;
mod perceive;
mod provision;
mod provision_ort;
mod provision_ros;
mod remote;
mod ros;
mod ros_scene;
mod rosenv;
mod sequence;
mod sshd;
mod synthetic;
mod synthetic_accuracy;
mod units;
mod wiring;
