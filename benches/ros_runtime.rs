//! The live runtime's speed over real ROS: `cargo bench --bench ros_runtime` (needs Debian's
//! ROS, installed by `bash tests/setup.sh`). A markdown table on stdout; docs/performance.md
//! has the figures.
//!
//! A real rosmaster on a free loopback port; `pepper-kit run` (the release binary) as its own
//! process; this bench as a second ROS node publishing a RealSense-like camera (zidane.jpg,
//! 1280x720 rgb8, and an aligned 16UC1 depth plane) stamped at the moment of publishing, and
//! subscribing to `/humans/fov`. For each input rate it reports the output rate and the
//! latency from image stamp to reception of the people message, early and late in the run
//! (a latency that grows would mean frames queue up behind); the network's own time is
//! measured separately on the same image in this process, so the runtime's overhead (ROS
//! decode, conversion, pairing, the geometric stages, serialisation and publishing) is the
//! difference; the decode of the images (before the node's clock starts) and their
//! conversion are also timed in this process.

use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime};

use pepper_kit::config::Settings;
use pepper_kit::perception::model::{Detector, PoseModel};
use pepper_kit::ros::msgs::{people_det_msgs, sensor_msgs, std_msgs};
use roslibrust::codegen::integral_types::Time;
use roslibrust::ros1::NodeHandle;

const PHASE: Duration = Duration::from_secs(10);

fn now_time() -> Time {
    let d = SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).unwrap();
    Time { secs: d.as_secs() as i32, nsecs: d.subsec_nanos() as i32 }
}

fn secs(t: &Time) -> f64 {
    t.secs as u32 as f64 + t.nsecs as f64 * 1e-9
}

fn wall() -> f64 {
    SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).unwrap().as_secs_f64()
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

struct Phase {
    rate_hz: f64,
    sent: usize,
    received: usize,
    latency_ms: Vec<f64>,
    early_ms: f64,
    late_ms: f64,
}

fn network_median_ms(root: &std::path::Path, rgb: &image::RgbImage) -> f64 {
    let settings = Settings::default();
    let model = PoseModel::load(&root.join("models/yolo11n-pose.onnx"), &settings.onnxruntime, settings.detect.imgsz)
        .expect("the pose model loads (run bash tests/setup.sh for ONNX Runtime)");
    let mut det = Detector::new(model, settings.detect.decode_params());
    let mut ms: Vec<f64> = (0..25)
        .map(|_| {
            let t = Instant::now();
            det.detect(rgb).unwrap();
            t.elapsed().as_secs_f64() * 1e3
        })
        .skip(5)
        .collect();
    percentile(&mut ms, 0.5)
}

/// Median milliseconds of `f` over `runs` runs.
fn median_ms(runs: usize, mut f: impl FnMut()) -> f64 {
    let mut ms: Vec<f64> = (0..runs)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    percentile(&mut ms, 0.5)
}

/// The runtime's own work on one frame, in this process: decoding the two image messages
/// from the wire, converting them, and building and encoding the output messages of a
/// frame with two people.
fn own_work_ms(colour: &sensor_msgs::Image, depth: &sensor_msgs::Image) -> Vec<(&'static str, f64)> {
    use pepper_kit::ros::image::{to_depth, to_rgb};
    let (cb, db) = (roslibrust_serde_rosmsg::to_vec(colour).unwrap(), roslibrust_serde_rosmsg::to_vec(depth).unwrap());
    let decode = median_ms(30, || {
        let c: sensor_msgs::Image = roslibrust_serde_rosmsg::from_slice(&cb).unwrap();
        let d: sensor_msgs::Image = roslibrust_serde_rosmsg::from_slice(&db).unwrap();
        std::hint::black_box((c, d));
    });
    let convert = median_ms(30, || {
        std::hint::black_box((to_rgb(colour).unwrap(), to_depth(depth, 0.001).unwrap()));
    });
    vec![("decode colour + depth messages (4.6 MB)", decode), ("convert to RGB and depth", convert)]
}

fn main() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    assert!(std::path::Path::new("/usr/bin/rosmaster").exists(), "needs rosmaster: run bash tests/setup.sh");
    let rgb = image::open(root.join("tests/data/images/zidane.jpg")).unwrap().to_rgb8();
    let (w, h) = rgb.dimensions();
    let network_ms = network_median_ms(&root, &rgb);

    let home = tempfile::tempdir().unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let uri = format!("http://127.0.0.1:{port}");
    let env = |c: &mut Command| {
        c.env("ROS_MASTER_URI", &uri).env("ROS_IP", "127.0.0.1").env("ROS_HOME", home.path());
    };
    let mut master = Command::new("/usr/bin/rosmaster");
    env(&mut master);
    let mut master: Child =
        master.args(["--core", "-p", &port.to_string()]).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        std::thread::sleep(Duration::from_millis(100));
    }
    let config = home.path().join("pepper-kit.toml");
    std::fs::write(&config, "[ros]\nstatus_period_s = 2.0\n").unwrap();
    let mut node = Command::new(env!("CARGO_BIN_EXE_pepper-kit"));
    env(&mut node);
    let node_out = home.path().join("node.out");
    let mut node = node
        .current_dir(&root)
        .args(["run", "--json", "--config", config.to_str().unwrap()])
        .stdout(std::fs::File::create(&node_out).unwrap())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();

    let mut own_work = Vec::new();
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
    let phases = rt.block_on(async {
        let nh = NodeHandle::new(&uri, "/bench_camera").await.unwrap();
        let colour = nh.advertise::<sensor_msgs::Image>("/camera/color/image_raw", 1, false).await.unwrap();
        let depth =
            nh.advertise::<sensor_msgs::Image>("/camera/aligned_depth_to_color/image_raw", 1, false).await.unwrap();
        let info = nh.advertise::<sensor_msgs::CameraInfo>("/camera/color/camera_info", 1, true).await.unwrap();
        let mut fov = nh.subscribe::<people_det_msgs::HumanDetectionFovArray>("/humans/fov", 100).await.unwrap();
        let k = [910.0, 0.0, 640.0, 0.0, 910.0, 360.0, 0.0, 0.0, 1.0];
        info.publish(&sensor_msgs::CameraInfo {
            header: std_msgs::Header { frame_id: "camera_color_optical_frame".into(), ..Default::default() },
            width: w,
            height: h,
            distortion_model: "plumb_bob".into(),
            D: vec![0.0; 5],
            K: k,
            ..Default::default()
        })
        .await
        .unwrap();
        let image = |encoding: &str, step: u32, data: Vec<u8>| sensor_msgs::Image {
            header: std_msgs::Header { frame_id: "camera_color_optical_frame".into(), ..Default::default() },
            width: w,
            height: h,
            encoding: encoding.into(),
            is_bigendian: 0,
            step,
            data,
        };
        let mut colour_msg = image("rgb8", w * 3, rgb.as_raw().clone());
        let mut depth_msg = image("16UC1", w * 2, (0..w * h).flat_map(|_| 2500u16.to_le_bytes()).collect());
        own_work = own_work_ms(&colour_msg, &depth_msg);
        // Let the node connect, and warm it up.
        tokio::time::sleep(Duration::from_secs(3)).await;
        let mut phases = Vec::new();
        for rate_hz in [5.0, 10.0, 15.0, 30.0] {
            let period = Duration::from_secs_f64(1.0 / rate_hz);
            let (mut sent, mut received, mut latency_ms) = (0usize, 0usize, Vec::new());
            let mut timed: Vec<(f64, f64)> = Vec::new();
            let start = Instant::now();
            let mut next = Instant::now();
            while start.elapsed() < PHASE {
                let stamp = now_time();
                colour_msg.header.stamp = stamp.clone();
                depth_msg.header.stamp = stamp;
                colour.publish(&colour_msg).await.unwrap();
                depth.publish(&depth_msg).await.unwrap();
                sent += 1;
                next += period;
                // Take what came back until the next frame is due.
                while let Ok(Some(Ok(m))) =
                    tokio::time::timeout(next.saturating_duration_since(Instant::now()), fov.next()).await
                {
                    let ms = (wall() - secs(&m.header.stamp)) * 1e3;
                    received += 1;
                    latency_ms.push(ms);
                    timed.push((start.elapsed().as_secs_f64(), ms));
                }
            }
            // Drain what is still in flight.
            while let Ok(Some(Ok(m))) = tokio::time::timeout(Duration::from_millis(500), fov.next()).await {
                received += 1;
                latency_ms.push((wall() - secs(&m.header.stamp)) * 1e3);
            }
            let mut early: Vec<f64> = timed.iter().filter(|(t, _)| *t < 3.0).map(|(_, l)| *l).collect();
            let mut late: Vec<f64> =
                timed.iter().filter(|(t, _)| *t > PHASE.as_secs_f64() - 3.0).map(|(_, l)| *l).collect();
            phases.push(Phase {
                rate_hz,
                sent,
                received,
                latency_ms,
                early_ms: percentile(&mut early, 0.5),
                late_ms: percentile(&mut late, 0.5),
            });
        }
        phases
    });
    // SAFETY: kill(2) on our own child.
    unsafe {
        libc::kill(node.id() as i32, libc::SIGTERM);
    }
    let _ = node.wait();
    let _ = master.kill();
    let _ = master.wait();
    let summary: serde_json::Value = std::fs::read_to_string(&node_out)
        .unwrap()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .find_map(|l| l.get("summary").cloned())
        .unwrap_or_default();

    println!("network alone (YOLO11n-pose, CPU, this process): median {network_ms:.1} ms");
    for (what, ms) in &own_work {
        println!("{what}: median {ms:.2} ms ({:.1} % of the network)", ms / network_ms * 100.0);
    }
    let processing = summary["processing_ms_mean"].as_f64().unwrap_or(f64::NAN);
    let network_in_node = summary["network_ms_mean"].as_f64().unwrap_or(f64::NAN);
    println!(
        "in the node: pair taken to published {processing:.1} ms, of which the network {network_in_node:.1} ms: own work {:.1} ms ({:.1} %); with the decode before it, {:.1} % of the network",
        processing - network_in_node,
        (processing - network_in_node) / network_in_node * 100.0,
        (processing - network_in_node + own_work[0].1) / network_in_node * 100.0,
    );

    println!(
        "node's own figures: arrival-to-publish mean {:.1} ms, of which the network {:.1} ms; {} frames processed, {} dropped",
        summary["latency_ms_mean"].as_f64().unwrap_or(f64::NAN),
        summary["network_ms_mean"].as_f64().unwrap_or(f64::NAN),
        summary["frames_processed"],
        summary["frames_dropped"],
    );
    println!();
    println!(
        "| input rate (Hz) | sent | people messages | output rate (Hz) | stamp-to-message median (ms) | p95 (ms) | median, first 3 s | median, last 3 s | overhead beyond the network (median) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for mut p in phases {
        let med = percentile(&mut p.latency_ms, 0.5);
        let p95 = percentile(&mut p.latency_ms, 0.95);
        println!(
            "| {:.0} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} ms ({:.0} %) |",
            p.rate_hz,
            p.sent,
            p.received,
            p.received as f64 / PHASE.as_secs_f64(),
            med,
            p95,
            p.early_ms,
            p.late_ms,
            med - network_ms,
            (med - network_ms) / network_ms * 100.0
        );
    }
}
