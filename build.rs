//! Generates the Rust types of the ROS messages pepper-kit speaks, with roslibrust's code
//! generator, from the vendored `.msg` files: the standard ones in `src/ros/msg/` and the
//! catkin packages shipped for the robot in `provisioning/ros/catkin/` (people_det_msgs,
//! hri_msgs). The MD5 sums are computed from these files exactly as ROS computes them.

use std::path::PathBuf;

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let paths = vec![root.join("src/ros/msg"), root.join("provisioning/ros/catkin")];
    for p in &paths {
        println!("cargo:rerun-if-changed={}", p.display());
    }
    let (source, files) = roslibrust_codegen::find_and_generate_ros_messages_without_ros_package_path(paths)
        .expect("the vendored ROS messages generate");
    for f in files {
        println!("cargo:rerun-if-changed={}", f.display());
    }
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("ros_msgs.rs");
    std::fs::write(&out, source.to_string()).expect("OUT_DIR is writable");
}
