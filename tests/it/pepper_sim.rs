//! A simulated Pepper for the live calibration tests, a ROS node of its own (roslibrust) on a
//! real master: naoqi_driver's side and the head's RealSense.
//!
//! - `/joint_angles` (`naoqi_bridge_msgs/JointAnglesWithSpeed`) is executed as naoqi_driver
//!   executes it, by `ALMotion.setAngles` (absolute) or `changeAngles` (relative): each head
//!   joint moves toward its target at `speed` times its top speed, targets clamped to the
//!   joints' ranges; a message naming an unknown joint, or with names and angles of different
//!   lengths, or a speed outside 0..1, is refused whole and complained about (on stdout).
//! - `/joint_states` at 50 Hz, stamped, with every body joint naoqi_driver lists (the head's
//!   first), positions, velocities and efforts.
//! - `/camera/color/image_raw` (`rgb8` or `bgr8`, 1280x720), `/camera/color/camera_info` and
//!   `/camera/aligned_depth_to_color/image_raw` (16UC1, mm) at about 10 Hz: the tag scene of [`super::calibrate`] rendered at the head's pose at the
//!   image's stamp, and, while the head moves, the average of the renders at the start and the
//!   end of a 40 ms exposure (a smeared, wrong image that only the settling logic keeps out).
//!
//! It runs in a child process (this test binary, its ignored test [`pepper_sim_process`]), so
//! that it gets the ROS environment of [`super::rosenv::Master`] (`ROS_IP`), which roslibrust
//! reads. It prints `sim: command ...`, `sim: complaint ...` and `sim: image STAMP still|moving`
//! lines; SIGTERM stops it.

use std::collections::VecDeque;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};
use roslibrust::codegen::integral_types::Time;
use serde::{Deserialize, Serialize};

use super::calibrate::{H, Scene, W, camera_info, depth_msg};
use super::rosenv::{Master, Proc};
use pepper_kit::perception::head::{HEAD_PITCH_LIMITS_RAD, HEAD_YAW_LIMIT_RAD};
use pepper_kit::ros::msgs::{naoqi_bridge_msgs, sensor_msgs, std_msgs};

/// The body joints naoqi_driver's /joint_states names on Pepper (ALMotion's "Body").
pub const PEPPER_JOINTS: [&str; 20] = [
    "HeadYaw",
    "HeadPitch",
    "HipRoll",
    "HipPitch",
    "KneePitch",
    "LShoulderPitch",
    "LShoulderRoll",
    "LElbowYaw",
    "LElbowRoll",
    "LWristYaw",
    "LHand",
    "RShoulderPitch",
    "RShoulderRoll",
    "RElbowYaw",
    "RElbowRoll",
    "RWristYaw",
    "RHand",
    "WheelFL",
    "WheelFR",
    "WheelB",
];

/// The head joints' top speeds, radians per second (the order of magnitude of Pepper's
/// ALMotion limits; the tests only need the head to take a while).
const TOP_SPEED: [f64; 2] = [7.33, 9.23];
const EXPOSURE_S: f64 = 0.04;

/// How the head moves.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum Behaviour {
    /// Executes /joint_angles.
    Obey,
    /// Subscribes to /joint_angles and counts the commands, but never moves (a robot asleep).
    Ignore,
    /// Moves itself (a technician's hand) through these poses (degrees) at this speed
    /// (rad/s), still for `dwell_s` at each, round and round; commands are counted, not executed.
    Script { poses: Vec<(f64, f64)>, dwell_s: f64, speed: f64 },
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SimConfig {
    pub behaviour: Behaviour,
    /// `rgb8` or `bgr8`.
    pub encoding: String,
    pub images: bool,
    pub camera_info: bool,
    pub depth: bool,
    pub joint_states: bool,
    /// The true camera_link in Head: translation and quaternion (w, x, y, z).
    pub mount: ([f64; 3], [f64; 4]),
    pub fps: f64,
    pub seed: u64,
}

impl SimConfig {
    pub fn new(behaviour: Behaviour, mount: &Isometry3<f64>) -> Self {
        let t = mount.translation.vector;
        let q = mount.rotation.into_inner();
        SimConfig {
            behaviour,
            encoding: "rgb8".into(),
            images: true,
            camera_info: true,
            depth: true,
            joint_states: true,
            mount: ([t.x, t.y, t.z], [q.w, q.i, q.j, q.k]),
            fps: 10.0,
            seed: 11,
        }
    }

    fn mount(&self) -> Isometry3<f64> {
        let ([x, y, z], [w, i, j, k]) = self.mount;
        Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_quaternion(Quaternion::new(w, i, j, k)))
    }
}

/// The running simulator (its process).
pub struct Sim {
    proc: Option<Proc>,
}

impl Sim {
    /// Starts the simulator against `master`.
    pub fn start(master: &Master, cfg: &SimConfig) -> Sim {
        let mut cmd = Command::new(std::env::current_exe().unwrap());
        master.env(&mut cmd).env("PEPPER_SIM", serde_json::to_string(cfg).unwrap()).args([
            "pepper_sim::pepper_sim_process",
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ]);
        let mut proc = Proc::spawn(cmd, master.home.path(), "pepper-sim");
        proc.wait_for("sim: ready", Duration::from_secs(60));
        Sim { proc: Some(proc) }
    }

    /// What it printed so far.
    pub fn log(&self) -> String {
        self.proc.as_ref().map(|p| p.stdout()).unwrap_or_default()
    }

    /// The commands it received.
    pub fn commands(&self) -> usize {
        self.log().lines().filter(|l| l.starts_with("sim: command")).count()
    }

    /// Its complaints about commands.
    pub fn complaints(&self) -> Vec<String> {
        self.log().lines().filter(|l| l.starts_with("sim: complaint")).map(str::to_string).collect()
    }

    /// Stops it, returning its output.
    pub fn stop(mut self) -> String {
        let p = self.proc.take().unwrap();
        p.sigterm();
        let f = p.finish(Duration::from_secs(10));
        format!("{}{}", f.stdout, f.stderr)
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        if let Some(p) = self.proc.take() {
            p.sigterm();
            let _ = p.finish(Duration::from_secs(10));
        }
    }
}

fn now() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_secs_f64()
}

fn header(t: f64, frame: &str) -> std_msgs::Header {
    std_msgs::Header {
        seq: 0,
        stamp: Time { secs: t.floor() as _, nsecs: ((t - t.floor()) * 1e9).round().min(999_999_999.0) as _ },
        frame_id: frame.into(),
    }
}

/// The head: where it is, where it goes, and its recent past (for the renderer).
struct Head {
    at: [f64; 2],
    target: [f64; 2],
    /// Radians per second, per joint.
    speed: [f64; 2],
    history: VecDeque<(f64, [f64; 2])>,
    /// Script mode: the pose index and when the head arrived there.
    script: (usize, Option<f64>),
}

impl Head {
    fn at_time(&self, t: f64) -> Option<[f64; 2]> {
        let i = self.history.iter().position(|(s, _)| *s >= t)?;
        if i == 0 {
            return Some(self.history[0].1);
        }
        let ((t0, a), (t1, b)) = (self.history[i - 1], self.history[i]);
        let f = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
        Some([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])])
    }
}

fn clamp_to_limits(t: [f64; 2]) -> [f64; 2] {
    let (lo, hi) = HEAD_PITCH_LIMITS_RAD;
    [t[0].clamp(-HEAD_YAW_LIMIT_RAD, HEAD_YAW_LIMIT_RAD), t[1].clamp(lo, hi)]
}

/// What ALMotion would refuse in a command: names and angles of different lengths, a speed
/// outside (0, 1], an unknown joint name.
fn check(m: &naoqi_bridge_msgs::JointAnglesWithSpeed) -> Result<(), String> {
    if m.joint_names.len() != m.joint_angles.len() {
        return Err(format!("{} joint names but {} angles", m.joint_names.len(), m.joint_angles.len()));
    }
    if !(m.speed > 0.0 && m.speed <= 1.0) {
        return Err(format!("speed {} is not a fraction of the top speed in (0, 1]", m.speed));
    }
    if let Some(n) = m.joint_names.iter().find(|n| !PEPPER_JOINTS.contains(&n.as_str())) {
        return Err(format!("unknown joint name '{n}'"));
    }
    Ok(())
}

/// ALMotion's setAngles (absolute) or changeAngles (relative) on the head joints.
fn execute(head: &mut Head, m: &naoqi_bridge_msgs::JointAnglesWithSpeed) {
    let mut target = head.target;
    for (n, a) in m.joint_names.iter().zip(&m.joint_angles) {
        let k = match n.as_str() {
            "HeadYaw" => 0,
            "HeadPitch" => 1,
            _ => continue,
        };
        target[k] = if m.relative == 0 { *a as f64 } else { head.at[k] + *a as f64 };
        head.speed[k] = TOP_SPEED[k] * m.speed as f64;
    }
    head.target = clamp_to_limits(target);
}

/// One physics step of `dt` seconds at time `t`.
fn step(head: &mut Head, behaviour: &Behaviour, t: f64, dt: f64) {
    if let Behaviour::Script { poses, dwell_s, speed } = behaviour {
        let (k, arrived) = head.script;
        let (y, p) = poses[k % poses.len()];
        head.target = clamp_to_limits([y.to_radians(), p.to_radians()]);
        head.speed = [*speed; 2];
        if head.at == head.target {
            match arrived {
                None => head.script.1 = Some(t),
                Some(a) if t - a >= *dwell_s => head.script = (k + 1, None),
                Some(_) => {}
            }
        }
    }
    if !matches!(behaviour, Behaviour::Ignore) {
        for k in 0..2 {
            let d = head.target[k] - head.at[k];
            let max = head.speed[k] * dt;
            head.at[k] = if d.abs() <= max { head.target[k] } else { head.at[k] + max * d.signum() };
        }
    }
    head.history.push_back((t, head.at));
    while head.history.front().is_some_and(|(s, _)| *s < t - 3.0) {
        head.history.pop_front();
    }
}

/// The render loop (a thread): images at the head's pose over each exposure.
fn render_loop(
    cfg: SimConfig,
    head: Arc<Mutex<Head>>,
    stop: Arc<AtomicBool>,
    tx: tokio::sync::mpsc::Sender<(sensor_msgs::Image, sensor_msgs::Image)>,
) {
    let scene = Scene::new(cfg.mount());
    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let period = Duration::from_secs_f64(1.0 / cfg.fps);
    while !stop.load(Ordering::Relaxed) {
        let started = Instant::now();
        let t = now();
        // Wait until the joint history covers the end of the exposure.
        let (a, b) = loop {
            let h = head.lock().unwrap();
            if let (Some(a), Some(b)) = (h.at_time(t - EXPOSURE_S / 2.0), h.at_time(t + EXPOSURE_S / 2.0)) {
                break (a, b);
            }
            drop(h);
            std::thread::sleep(Duration::from_millis(5));
            if stop.load(Ordering::Relaxed) {
                return;
            }
        };
        let deg = |v: [f64; 2]| (v[0].to_degrees(), v[1].to_degrees());
        let (g0, depth) = scene.render(deg(a).0, deg(a).1, &mut rng);
        let gray = if a == b {
            g0
        } else {
            let (g1, _) = scene.render(deg(b).0, deg(b).1, &mut rng);
            image::GrayImage::from_fn(W, H, |x, y| {
                image::Luma([(g0.get_pixel(x, y).0[0] as u16 + g1.get_pixel(x, y).0[0] as u16).div_ceil(2) as u8])
            })
        };
        // A warm tint, so that the channel order matters.
        let bgr = cfg.encoding == "bgr8";
        let data: Vec<u8> = gray
            .as_raw()
            .iter()
            .flat_map(|v| {
                let b = (*v as u16 * 7 / 8) as u8;
                if bgr { [b, *v, *v] } else { [*v, *v, b] }
            })
            .collect();
        let img = sensor_msgs::Image {
            header: header(t, "camera_color_optical_frame"),
            height: H,
            width: W,
            encoding: cfg.encoding.clone(),
            is_bigendian: 0,
            step: W * 3,
            data,
        };
        let depth = depth_msg(header(t + 0.002, "camera_color_optical_frame"), &depth);
        println!("sim: image {t:?} {}", if a == b { "still" } else { "moving" });
        if tx.blocking_send((img, depth)).is_err() {
            return;
        }
        if let Some(rest) = period.checked_sub(started.elapsed()) {
            std::thread::sleep(rest);
        }
    }
}

async fn node(cfg: SimConfig, stop: Arc<AtomicBool>) {
    let uri = std::env::var("ROS_MASTER_URI").unwrap();
    let nh = roslibrust::ros1::NodeHandle::new(&uri, "/pepper_sim").await.unwrap();
    let head = Arc::new(Mutex::new(Head {
        at: [0.0, 0.0],
        target: [0.0, 0.0],
        speed: [0.0, 0.0],
        history: VecDeque::new(),
        script: (0, None),
    }));
    let mut commands = nh.subscribe::<naoqi_bridge_msgs::JointAnglesWithSpeed>("/joint_angles", 10).await.unwrap();
    let joint_pub = nh.advertise::<sensor_msgs::JointState>("/joint_states", 10, false).await.unwrap();
    let image_pub = nh.advertise::<sensor_msgs::Image>("/camera/color/image_raw", 2, false).await.unwrap();
    let info_pub = nh.advertise::<sensor_msgs::CameraInfo>("/camera/color/camera_info", 2, false).await.unwrap();
    let depth_pub =
        nh.advertise::<sensor_msgs::Image>("/camera/aligned_depth_to_color/image_raw", 2, false).await.unwrap();
    {
        let (head, behaviour) = (head.clone(), cfg.behaviour.clone());
        tokio::spawn(async move {
            while let Some(m) = commands.next().await {
                let Ok(m) = m else { continue };
                println!(
                    "sim: command {:?} {:?} speed {} relative {}",
                    m.joint_names, m.joint_angles, m.speed, m.relative
                );
                match check(&m) {
                    Err(e) => println!("sim: complaint: {e}"),
                    Ok(()) if matches!(behaviour, Behaviour::Obey) => execute(&mut head.lock().unwrap(), &m),
                    Ok(()) => {}
                }
            }
        });
    }
    let (tx, mut rx) = tokio::sync::mpsc::channel::<(sensor_msgs::Image, sensor_msgs::Image)>(2);
    if cfg.images || cfg.camera_info {
        let (cfg, head, stop) = (cfg.clone(), head.clone(), stop.clone());
        std::thread::spawn(move || render_loop(cfg, head, stop, tx));
    }
    let (images, infos, depths) = (cfg.images, cfg.camera_info, cfg.depth);
    tokio::spawn(async move {
        while let Some((img, depth)) = rx.recv().await {
            let t = pepper_kit::ros::image::stamp_secs(&img.header);
            if infos {
                let _ = info_pub.publish(&camera_info(header(t, "camera_color_optical_frame"))).await;
            }
            if images {
                let _ = image_pub.publish(&img).await;
            }
            if depths {
                let _ = depth_pub.publish(&depth).await;
            }
        }
    });
    println!("sim: ready");
    let noise = Normal::new(0.0, 5e-5).unwrap();
    let mut rng = StdRng::seed_from_u64(cfg.seed + 1);
    let mut last = now();
    let mut tick = tokio::time::interval(Duration::from_millis(20));
    while !stop.load(Ordering::Relaxed) && std::os::unix::process::parent_id() != 1 {
        tick.tick().await;
        let t = now();
        let at = {
            let mut h = head.lock().unwrap();
            step(&mut h, &cfg.behaviour, t, t - last);
            h.at
        };
        last = t;
        if cfg.joint_states {
            let mut position: Vec<f64> = PEPPER_JOINTS.iter().map(|_| 0.0).collect();
            position[0] = at[0] + noise.sample(&mut rng);
            position[1] = at[1] + noise.sample(&mut rng);
            position[3] = -0.03;
            let m = sensor_msgs::JointState {
                header: header(t, ""),
                name: PEPPER_JOINTS.iter().map(|s| s.to_string()).collect(),
                position,
                velocity: vec![0.0; PEPPER_JOINTS.len()],
                effort: vec![0.0; PEPPER_JOINTS.len()],
            };
            let _ = joint_pub.publish(&m).await;
        }
    }
    println!("sim: stopping");
}

/// The simulator's process: runs only when started by [`Sim::start`] (PEPPER_SIM set).
#[test]
#[ignore = "the simulated Pepper's process, started by the live calibration tests"]
fn pepper_sim_process() {
    let Ok(cfg) = std::env::var("PEPPER_SIM") else { return };
    let cfg: SimConfig = serde_json::from_str(&cfg).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    for s in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(s, stop.clone()).unwrap();
    }
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    rt.block_on(node(cfg, stop.clone()));
    stop.store(true, Ordering::Relaxed);
    rt.shutdown_timeout(Duration::from_millis(300));
}
