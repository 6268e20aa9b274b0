//! ROS 1: pepper-kit as a ROS node, spoken natively (TCPROS and XML-RPC through roslibrust).
//!
//! - [`msgs`]: the message types, generated from the vendored `.msg` files;
//! - [`names`]: node names, namespaces and `from:=to` remapping, as every ROS node takes them;
//! - [`image`]: `sensor_msgs/Image` and `CameraInfo` to the perception stages' types;
//! - [`sync`]: pairing colour and depth by stamp, keeping only the newest pair;
//! - [`publish`]: the output messages of one frame (people_det_msgs, ROS4HRI, TF, markers);
//! - [`frame`]: one colour/depth pair through the pipeline, shared by the live node and the replay;
//! - [`node`]: the live node (`pepper-kit run`);
//! - [`status_file`]: the runtime's status file, read by `deploy`'s health check;
//! - [`replay`]: the pipeline on a recorded bag (`pepper-kit perceive --bag`).

pub mod frame;
pub mod from_frames;
pub mod image;
pub mod msgs;
pub mod names;
pub mod node;
pub mod publish;
pub mod rates;
pub mod replay;
pub mod settings;
pub mod status_file;
pub mod sync;

/// Runs one ROS session (`what` names it in errors) on its own tokio runtime, then gives its
/// tasks 300 ms to finish: shared by the live node and `calibrate --ros`.
pub fn block_on<T>(
    what: &str,
    session: impl std::future::Future<Output = crate::error::Result<T>>,
) -> crate::error::Result<T> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| crate::error::Error::runtime(format!("starting {what}'s runtime"), e.to_string()))?;
    let result = runtime.block_on(session);
    runtime.shutdown_timeout(std::time::Duration::from_millis(300));
    result
}
