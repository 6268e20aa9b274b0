//! The live node behind `pepper-kit run`: subscribes to the camera, runs the perception
//! pipeline on the newest colour/depth pair, and publishes people.
//!
//! Three parts run at once. Subscriber tasks (tokio) receive messages and only file them: the
//! newest few of each stream wait in a [`Pairer`]. One worker thread takes the newest complete
//! pair whenever it is free, so a slow network skips frames instead of falling behind; drops
//! are counted. A publisher task sends each frame's messages. The node never exits on bad
//! input: a malformed message, a missing camera_info or a camera that stops is said once and
//! waited out. It exits on SIGTERM or SIGINT within a second, and when the master cannot be
//! reached it retries, saying so once. A master that restarts has forgotten the node (ROS 1
//! masters keep no state): the node then exits with an error, for systemd to start it anew.

use std::collections::{HashMap, HashSet};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use roslibrust::ros1::{NodeHandle, Publisher};
use serde::Serialize;
use tokio::sync::mpsc;

use super::frame::{Camera, Detect, FrameProcessor, InputTopics};
use super::image::stamp_secs;
use super::msgs::{geometry_msgs, hri_msgs, people_det_msgs, sensor_msgs, tf2_msgs, visualization_msgs};
use super::names::RosNames;
use super::publish::FrameMessages;
use super::settings::{DepthMode, RosSettings};
use super::sync::Pairer;
use crate::error::{Error, Result};
use crate::perception::frames::OutputFrame;
use crate::perception::joints::{HeadSource, JointBuffer, Refused, head_from_joint_state};
use crate::perception::pipeline::PerceiveParams;

/// Everything the node needs besides the network.
#[derive(Clone, Debug)]
pub struct NodeOptions {
    pub ros: RosSettings,
    pub names: RosNames,
    pub master_uri: String,
    pub params: PerceiveParams,
    pub frame: OutputFrame,
    /// The name of the frame levelled by the accelerometer (`frame.level_frame_id`).
    pub level_frame_id: String,
    /// Metres per unit of 16UC1 depth.
    pub depth_scale: f32,
    /// With a calibration in Head: an image farther than this from the nearest joint sample is
    /// refused, seconds (`frame.joints_tolerance_s`).
    pub joints_tolerance_s: f64,
}

/// How long the node keeps head joint samples, seconds (images arrive some 50-100 ms late).
const JOINT_HORIZON_S: f64 = 2.0;

/// Files a JointState's head angles; why not (a kind, said once, and a text).
fn file_joint_state(s: &Shared, m: &sensor_msgs::JointState) -> std::result::Result<(), (&'static str, String)> {
    let joints = head_from_joint_state(&m.name, &m.position).map_err(|e| ("no-head", e))?;
    let stamp = stamp_secs(&m.header);
    let mut inbox = s.inbox();
    if let Some(HeadSource::Joints { buffer, .. }) = inbox.1.head.as_mut() {
        match buffer.push(stamp, joints) {
            // A clock that jumped back by more than the tolerance (a publisher or a bag
            // restarted): start again from this sample.
            Err(Refused::NotIncreasing { newest, .. }) if newest - stamp > buffer.tolerance_s && stamp > 0.0 => {
                *buffer = JointBuffer::new(buffer.tolerance_s, buffer.horizon_s);
                let _ = buffer.push(stamp, joints);
            }
            Err(e @ Refused::NotIncreasing { .. }) => {
                let why = if stamp == 0.0 {
                    "its header stamp is 0: the publisher does not stamp"
                } else {
                    "two publishers?"
                };
                return Err(("joints-order", format!("{e} ({why})")));
            }
            Err(e) => return Err(("joints-range", e.to_string())),
            Ok(()) => {}
        }
    }
    Ok(())
}

/// A status line: rates over the last period and totals.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Status {
    pub uptime_s: f64,
    /// Messages received per second, colour and depth.
    pub colour_hz: f64,
    pub depth_hz: f64,
    /// Frames processed (published) per second.
    pub processed_hz: f64,
    pub frames_processed: u64,
    /// Frames never processed: superseded while the runtime was busy, or without a partner.
    pub frames_dropped: u64,
    /// Messages refused (malformed, wrong encoding, no camera_info yet).
    pub messages_refused: u64,
    /// From the later of the pair's arrival to its messages being published, milliseconds.
    pub latency_ms_mean: Option<f64>,
    pub latency_ms_max: Option<f64>,
    /// From the worker taking the pair to its messages being published, milliseconds: the
    /// network plus the runtime's own work (conversion, the geometric stages, publishing).
    pub processing_ms_mean: Option<f64>,
    /// The network's share of that, milliseconds.
    pub network_ms_mean: Option<f64>,
    pub people_tracked: usize,
    /// The naoqi_driver's topic prefix found on the master, if any.
    pub naoqi_prefix: Option<String>,
    /// With a calibration in Head: the last placed frame's head angles and where they came from.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub head: Option<crate::perception::joints::HeadState>,
    /// Frames not placed for stale or missing head joints (also counted in `messages_refused`).
    pub frames_stale_joints: u64,
    /// JointState messages refused (no HeadYaw/HeadPitch, out of range, stamps going back).
    pub joint_states_refused: u64,
}

/// The node's running totals, for the status file (sampled about once a second).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Totals {
    /// Colour frames received.
    pub frames_in: u64,
    pub frames_processed: u64,
    /// Frames never processed (superseded, or without a partner).
    pub drops: u64,
    /// People tracked in the last processed frame.
    pub people: u32,
}

/// How often [`run`] reports its [`Totals`].
pub const TICK: Duration = Duration::from_secs(1);

#[derive(Default)]
struct Counters {
    colour: AtomicU64,
    depth: AtomicU64,
    refused: AtomicU64,
    stale_joints: AtomicU64,
    joints_refused: AtomicU64,
}

/// A message with the moment it arrived.
type Arrived<T> = (Instant, T);

/// The frames waiting to be paired, and the latest calibration.
type Inbox = (Pairer<Arrived<sensor_msgs::Image>, Arrived<sensor_msgs::Image>>, Camera);

struct Shared {
    inbox: Mutex<Inbox>,
    ready: Condvar,
    stop: AtomicBool,
    counters: Counters,
}

impl Shared {
    fn inbox(&self) -> std::sync::MutexGuard<'_, Inbox> {
        self.inbox.lock().expect("no thread panics holding the inbox")
    }
}

/// One processed frame, for the publisher task.
struct Published {
    messages: FrameMessages,
    arrived: Instant,
    /// When the worker took the pair.
    taken: Instant,
    network: Duration,
    people: usize,
    head: Option<crate::perception::joints::HeadState>,
}

/// Says each kind of problem once, then counts it quietly.
#[derive(Default)]
struct Once {
    said: HashSet<String>,
}

impl Once {
    fn warn(&mut self, kind: &str, text: impl std::fmt::Display) {
        if self.said.insert(kind.to_string()) {
            tracing::warn!("{text} (said once; counted in the status)");
        }
    }
}

/// The topics of the node, resolved (also the output topics of `perceive --out-bag`).
#[derive(Clone, Debug)]
pub struct Topics {
    pub input: InputTopics,
    pub fov: String,
    pub tracked: String,
    /// The prefix of the per-body topics (`<bodies>/<id>/skeleton2d`, `.../position`).
    pub bodies: String,
    pub tf: String,
    /// The latched static transforms (the calibration Head -> camera_link).
    pub tf_static: String,
    pub markers: String,
    pub turned_away: String,
}

impl Topics {
    pub fn new(ros: &RosSettings, n: &RosNames) -> Self {
        Topics {
            input: input_topics(ros, n),
            fov: n.resolve("humans/fov"),
            tracked: n.resolve("humans/bodies/tracked"),
            bodies: n.resolve("humans/bodies"),
            tf: n.resolve("/tf"),
            tf_static: n.resolve("/tf_static"),
            markers: n.resolve("~markers"),
            turned_away: n.resolve("~turned_away"),
        }
    }
}

/// The input topics of the settings, resolved and remapped.
pub fn input_topics(ros: &RosSettings, n: &RosNames) -> InputTopics {
    InputTopics {
        colour: n.resolve(&ros.color_topic),
        colour_info: n.resolve(&ros.color_info_topic),
        depth: n.resolve(ros.depth_image_topic()),
        depth_info: n.resolve(&ros.depth_info_topic),
        extrinsics: n.resolve(&ros.extrinsics_topic),
        joint_states: n.resolve(&ros.joint_states_topic),
    }
}

/// The accelerometer topic that levels the output frame: `ros.accel_topic`, resolved, when it
/// is set and nothing else places the camera (no extrinsics, no fixed `frame.accel_optical`).
pub fn levelling_accel_topic(ros: &RosSettings, frame: &OutputFrame, n: &RosNames) -> Option<String> {
    (!ros.accel_topic.is_empty() && frame.is_camera_link()).then(|| n.resolve(&ros.accel_topic))
}

/// The naoqi_driver's topic prefix among the master's topics: `/naoqi_driver` on recent
/// drivers, `/pepper_robot` on older launch files; found by its front camera or its sonar.
pub fn naoqi_prefix<'a>(topics: impl IntoIterator<Item = &'a str>) -> Option<String> {
    topics.into_iter().find_map(|t| {
        ["/camera/front/image_raw", "/sonar/front", "/camera/bottom/image_raw"]
            .iter()
            .find_map(|suffix| t.strip_suffix(suffix))
            .filter(|prefix| !prefix.is_empty())
            .map(str::to_string)
    })
}

async fn connect(opts: &NodeOptions, shared: &Shared) -> Option<NodeHandle> {
    let mut said = false;
    loop {
        if shared.stop.load(Ordering::Relaxed) {
            return None;
        }
        match NodeHandle::new(&opts.master_uri, &opts.names.node).await {
            Ok(nh) => {
                tracing::info!(master = %opts.master_uri, node = %opts.names.node, "connected to the ROS master");
                return Some(nh);
            }
            Err(e) => {
                if !said {
                    tracing::warn!(
                        "the ROS master at {} does not answer ({e}); retrying every {} s (is roscore running? is ROS_MASTER_URI right?)",
                        opts.master_uri,
                        opts.ros.master_retry_s
                    );
                    said = true;
                }
                let until = Instant::now() + Duration::from_secs_f64(opts.ros.master_retry_s);
                while Instant::now() < until && !shared.stop.load(Ordering::Relaxed) {
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
            }
        }
    }
}

fn node_error(what: &str, e: impl std::fmt::Display) -> Error {
    Error::runtime(what.to_string(), e.to_string())
        .with_hint("check the ROS master and the topic names (`rostopic list`)")
}

/// The messages a subscriber skipped, from its `Lagged(n)` error (roslibrust does not export
/// the error type, so it is read from its debug form).
fn lagged(e: &impl std::fmt::Debug) -> Option<u64> {
    format!("{e:?}").strip_prefix("Lagged(")?.strip_suffix(')')?.parse().ok()
}

/// Subscribes to `topic` and files its messages with `file` in a task of their own.
async fn subscribe<T, F>(
    nh: &NodeHandle,
    topic: &str,
    queue: usize,
    shared: &Arc<Shared>,
    file: F,
) -> Result<tokio::task::JoinHandle<()>>
where
    T: roslibrust::RosMessageType,
    F: Fn(&Shared, T) + Send + 'static,
{
    let sub = nh.subscribe::<T>(topic, queue).await.map_err(|e| node_error(&format!("subscribing to {topic}"), e))?;
    Ok(tokio::spawn(pump(sub, topic.to_string(), shared.clone(), file)))
}

/// Files every message of a subscription into the shared state with `file`.
async fn pump<T, F>(mut sub: roslibrust::ros1::Subscriber<T>, topic: String, shared: Arc<Shared>, file: F)
where
    T: roslibrust::RosMessageType,
    F: Fn(&Shared, T) + Send + 'static,
{
    let mut once = Once::default();
    while let Some(next) = sub.next().await {
        match next {
            Ok(msg) => file(&shared, msg),
            Err(e) if lagged(&e).is_some() => {
                shared.inbox().0.dropped += lagged(&e).unwrap_or(0);
            }
            Err(e) => {
                shared.counters.refused.fetch_add(1, Ordering::Relaxed);
                once.warn("malformed", format!("a malformed message on {topic}: {e}"));
            }
        }
    }
}

/// Everything the worker thread keeps between frames.
struct Worker {
    frames: FrameProcessor,
    topics: Topics,
    camera_timeout_s: f64,
    once: Once,
}

impl Worker {
    /// Takes pairs until told to stop.
    fn run(mut self, shared: Arc<Shared>, out: mpsc::UnboundedSender<Published>) {
        let mut last_frame = Instant::now();
        let mut stopped_said = false;
        let mut any_frame = false;
        loop {
            let job = {
                let mut guard = shared.inbox();
                loop {
                    if shared.stop.load(Ordering::Relaxed) {
                        return;
                    }
                    if let Some((_, colour, depth)) = guard.0.take() {
                        break Some((colour, depth, guard.1.clone()));
                    }
                    let (g, timeout) = shared
                        .ready
                        .wait_timeout(guard, Duration::from_millis(100))
                        .expect("no thread panics holding the lock");
                    guard = g;
                    if timeout.timed_out() {
                        break None;
                    }
                }
            };
            let Some(((colour_at, colour), (depth_at, depth), camera)) = job else {
                let quiet = last_frame.elapsed().as_secs_f64();
                if quiet > self.camera_timeout_s && !stopped_said {
                    let (colour, depth) = (&self.topics.input.colour, &self.topics.input.depth);
                    if any_frame {
                        tracing::warn!(
                            "no colour and depth frames for {quiet:.1} s on {colour} and {depth}: is the camera running? (waiting)"
                        );
                    } else {
                        tracing::info!("waiting for the first colour and depth frames on {colour} and {depth}");
                    }
                    stopped_said = true;
                }
                continue;
            };
            if stopped_said && any_frame {
                tracing::info!(
                    "frames are back on {} after {:.1} s",
                    self.topics.input.colour,
                    last_frame.elapsed().as_secs_f64()
                );
            }
            (last_frame, any_frame, stopped_said) = (Instant::now(), true, false);
            let taken = Instant::now();
            match self.frames.process(&colour, &depth, &camera) {
                Ok(f) => {
                    let arrived = colour_at.max(depth_at);
                    let published = Published {
                        messages: f.messages,
                        arrived,
                        taken,
                        network: f.network,
                        people: f.state.people.len(),
                        head: f.state.head.clone(),
                    };
                    if out.send(published).is_err() {
                        return;
                    }
                }
                Err(refusal) => {
                    shared.counters.refused.fetch_add(1, Ordering::Relaxed);
                    if matches!(refusal.kind, "stale-joints" | "no-joints") {
                        shared.counters.stale_joints.fetch_add(1, Ordering::Relaxed);
                    }
                    self.once.warn(refusal.kind, refusal.text);
                }
            }
        }
    }
}

/// The per-body publishers of one tracked person.
struct BodyPublishers {
    skeleton: Publisher<hri_msgs::Skeleton2D>,
    position: Publisher<geometry_msgs::PointStamped>,
    last_seen: Instant,
}

/// Publishes every processed frame; keeps the status figures.
struct Outputs {
    nh: NodeHandle,
    topics: Topics,
    fov: Publisher<people_det_msgs::HumanDetectionFovArray>,
    tracked: Publisher<hri_msgs::IdsList>,
    tf: Publisher<tf2_msgs::TFMessage>,
    markers: Publisher<visualization_msgs::MarkerArray>,
    turned_away: Publisher<hri_msgs::IdsList>,
    bodies: HashMap<String, BodyPublishers>,
    once: Once,
}

/// How long a body's topics stay advertised after the person was last seen.
const BODY_TOPIC_LINGER: Duration = Duration::from_secs(10);

impl Outputs {
    async fn new(nh: NodeHandle, topics: Topics) -> Result<Self> {
        let e = |t: &str, err| node_error(&format!("advertising {t}"), err);
        Ok(Outputs {
            fov: nh.advertise(&topics.fov, 5, false).await.map_err(|err| e(&topics.fov, err))?,
            tracked: nh.advertise(&topics.tracked, 5, false).await.map_err(|err| e(&topics.tracked, err))?,
            tf: nh.advertise(&topics.tf, 20, false).await.map_err(|err| e(&topics.tf, err))?,
            markers: nh.advertise(&topics.markers, 5, false).await.map_err(|err| e(&topics.markers, err))?,
            turned_away: nh
                .advertise(&topics.turned_away, 5, false)
                .await
                .map_err(|err| e(&topics.turned_away, err))?,
            nh,
            topics,
            bodies: HashMap::new(),
            once: Once::default(),
        })
    }

    async fn publish(&mut self, m: &FrameMessages) {
        let results = [
            ("fov", self.fov.publish(&m.fov).await.err()),
            ("tracked", self.tracked.publish(&m.tracked).await.err()),
            ("markers", self.markers.publish(&m.markers).await.err()),
            ("turned_away", self.turned_away.publish(&m.turned_away).await.err()),
        ];
        for (what, err) in results {
            if let Some(e) = err {
                self.once.warn(what, format!("publishing {what} failed: {e}"));
            }
        }
        if !m.tf.transforms.is_empty()
            && let Err(e) = self.tf.publish(&m.tf).await
        {
            self.once.warn("tf", format!("publishing {} failed: {e}", self.topics.tf));
        }
        let now = Instant::now();
        for (id, skeleton, position) in &m.bodies {
            if !self.bodies.contains_key(id) {
                let base = format!("{}/{id}", self.topics.bodies);
                let skeleton = self.nh.advertise(&format!("{base}/skeleton2d"), 5, false).await;
                let position = self.nh.advertise(&format!("{base}/position"), 5, false).await;
                match (skeleton, position) {
                    (Ok(skeleton), Ok(position)) => {
                        self.bodies.insert(id.clone(), BodyPublishers { skeleton, position, last_seen: now });
                    }
                    (Err(e), _) | (_, Err(e)) => {
                        self.once.warn("body", format!("advertising {base}/... failed: {e}"));
                        continue;
                    }
                }
            }
            let body = self.bodies.get_mut(id).expect("inserted above");
            body.last_seen = now;
            let _ = body.skeleton.publish(skeleton).await;
            let _ = body.position.publish(position).await;
        }
        self.bodies.retain(|_, b| now.duration_since(b.last_seen) < BODY_TOPIC_LINGER);
    }
}

/// The figures of a span of time (a status period, or the whole run).
struct Span {
    start: Instant,
    /// The input counters when the span began.
    colour0: u64,
    depth0: u64,
    processed: u64,
    latency_ms: Vec<f64>,
    processing_ms: Vec<f64>,
    network_ms: Vec<f64>,
}

impl Span {
    fn new(counters: &Counters) -> Span {
        Span {
            start: Instant::now(),
            colour0: counters.colour.load(Ordering::Relaxed),
            depth0: counters.depth.load(Ordering::Relaxed),
            processed: 0,
            latency_ms: Vec::new(),
            processing_ms: Vec::new(),
            network_ms: Vec::new(),
        }
    }

    /// A frame published now.
    fn add(&mut self, p: &Published) {
        self.processed += 1;
        self.latency_ms.push(p.arrived.elapsed().as_secs_f64() * 1e3);
        self.processing_ms.push(p.taken.elapsed().as_secs_f64() * 1e3);
        self.network_ms.push(p.network.as_secs_f64() * 1e3);
    }

    /// The status over this span; `run` is the whole run's span (for the totals).
    fn status(
        &self,
        run: &Span,
        shared: &Shared,
        people: usize,
        naoqi: &Option<String>,
        head: &Option<crate::perception::joints::HeadState>,
    ) -> Status {
        let dt = self.start.elapsed().as_secs_f64().max(1e-6);
        let rate = |now: &AtomicU64, then: u64| (now.load(Ordering::Relaxed) - then) as f64 / dt;
        Status {
            uptime_s: run.start.elapsed().as_secs_f64(),
            colour_hz: rate(&shared.counters.colour, self.colour0),
            depth_hz: rate(&shared.counters.depth, self.depth0),
            processed_hz: self.processed as f64 / dt,
            frames_processed: run.processed,
            frames_dropped: shared.inbox().0.dropped,
            messages_refused: shared.counters.refused.load(Ordering::Relaxed),
            latency_ms_mean: mean(&self.latency_ms),
            latency_ms_max: self.latency_ms.iter().copied().reduce(f64::max),
            processing_ms_mean: mean(&self.processing_ms),
            network_ms_mean: mean(&self.network_ms),
            people_tracked: people,
            naoqi_prefix: naoqi.clone(),
            head: head.clone(),
            frames_stale_joints: shared.counters.stale_joints.load(Ordering::Relaxed),
            joint_states_refused: shared.counters.joints_refused.load(Ordering::Relaxed),
        }
    }
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// How often the node checks that the master still knows it.
const MASTER_CHECK: Duration = Duration::from_secs(2);

/// What the master says of this node.
enum MasterState {
    /// It lists the node's people topic.
    Knows,
    /// It does not answer.
    Silent(String),
    /// It answers without the node's topic: it restarted and forgot the node.
    Forgot,
}

async fn check_master(nh: &NodeHandle, own_topic: &str) -> MasterState {
    match tokio::time::timeout(Duration::from_secs(2), roslibrust::GraphProvider::list_topics(nh)).await {
        Ok(Ok(topics)) if topics.iter().any(|t| t.name == own_topic) => MasterState::Knows,
        Ok(Ok(_)) => MasterState::Forgot,
        Ok(Err(e)) => MasterState::Silent(e.to_string()),
        Err(_) => MasterState::Silent("no answer within 2 s".to_string()),
    }
}

/// What [`run`] reports while it runs.
pub struct Reports<'a> {
    /// Called every status period (`ros.status_period_s`).
    pub on_status: &'a mut dyn FnMut(&Status),
    /// Called every [`TICK`] with the running totals, from the node's main loop (so a stuck
    /// node stops reporting).
    pub on_tick: &'a mut dyn FnMut(&Totals),
}

/// Runs the node until `stop` is set (by SIGTERM or SIGINT in the CLI), reporting through
/// `reports`; the whole run's figures are returned.
pub fn run(
    opts: NodeOptions,
    detector: Box<dyn Detect>,
    stop: Arc<AtomicBool>,
    reports: Reports<'_>,
) -> Result<Status> {
    super::block_on("the ROS node", run_async(opts, detector, stop, reports))
}

async fn run_async(
    opts: NodeOptions,
    detector: Box<dyn Detect>,
    stop: Arc<AtomicBool>,
    reports: Reports<'_>,
) -> Result<Status> {
    let Reports { on_status, on_tick } = reports;
    let started = Instant::now();
    let shared = Arc::new(Shared {
        inbox: Mutex::new((Pairer::new(opts.ros.sync_slop_s, 4), Camera::default())),
        ready: Condvar::new(),
        stop: AtomicBool::new(false),
        counters: Counters::default(),
    });
    // The stop flag of the CLI, mirrored into the shared state by the main loop below.
    let stopping = || stop.load(Ordering::Relaxed);
    let watcher = {
        let (stop, shared) = (stop.clone(), shared.clone());
        tokio::spawn(async move {
            while !stop.load(Ordering::Relaxed) {
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            shared.stop.store(true, Ordering::Relaxed);
            shared.ready.notify_all();
        })
    };
    let Some(nh) = connect(&opts, &shared).await else {
        return Ok(Status::default());
    };
    let topics = Topics::new(&opts.ros, &opts.names);
    let naoqi = match roslibrust::GraphProvider::list_topics(&nh).await {
        Ok(list) => naoqi_prefix(list.iter().map(|t| t.name.as_str())),
        Err(_) => None,
    };
    if let Some(p) = &naoqi {
        tracing::info!("naoqi_driver publishes under {p}");
    }

    // Subscriptions: the images keep few messages (the pairer holds the rest); the
    // calibration topics are latched by the driver.
    let t = &topics.input;
    let mut tasks = vec![
        subscribe(&nh, &t.colour, 2, &shared, |s: &Shared, m: sensor_msgs::Image| {
            s.counters.colour.fetch_add(1, Ordering::Relaxed);
            s.inbox().0.push_colour(stamp_secs(&m.header), (Instant::now(), m));
            s.ready.notify_one();
        })
        .await?,
        subscribe(&nh, &t.depth, 2, &shared, |s: &Shared, m: sensor_msgs::Image| {
            s.counters.depth.fetch_add(1, Ordering::Relaxed);
            s.inbox().0.push_depth(stamp_secs(&m.header), (Instant::now(), m));
            s.ready.notify_one();
        })
        .await?,
        subscribe(&nh, &t.colour_info, 1, &shared, |s: &Shared, m| s.inbox().1.colour_info = Some(m)).await?,
    ];
    if opts.ros.depth_mode == DepthMode::Unaligned {
        tasks.push(subscribe(&nh, &t.depth_info, 1, &shared, |s: &Shared, m| s.inbox().1.depth_info = Some(m)).await?);
        tasks.push(subscribe(&nh, &t.extrinsics, 1, &shared, |s: &Shared, m| s.inbox().1.extrinsics = Some(m)).await?);
    }
    let accel = levelling_accel_topic(&opts.ros, &opts.frame, &opts.names);
    if let Some(accel) = &accel {
        tasks.push(
            subscribe(&nh, accel, 20, &shared, |s: &Shared, m: sensor_msgs::Imu| s.inbox().1.add_accel(&m)).await?,
        );
    }
    let mut static_tf = None;
    if let Some(mount) = &opts.frame.head_mount {
        shared.inbox().1.head = Some(HeadSource::Joints {
            name: t.joint_states.clone(),
            buffer: JointBuffer::new(opts.joints_tolerance_s, JOINT_HORIZON_S),
        });
        let once = Mutex::new(Once::default());
        let topic = t.joint_states.clone();
        tasks.push(
            subscribe(&nh, &t.joint_states, 50, &shared, move |s: &Shared, m: sensor_msgs::JointState| {
                if let Err(e) = file_joint_state(s, &m) {
                    s.counters.joints_refused.fetch_add(1, Ordering::Relaxed);
                    let mut once = once.lock().expect("no thread panics holding it");
                    once.warn(e.0, format!("{topic}: {} (said once; the message is skipped)", e.1));
                }
            })
            .await?,
        );
        // The calibration on the latched /tf_static, once: tf then chains naoqi_driver's
        // base_link -> Head to camera_link.
        let tf_static = topics.tf_static.clone();
        let publisher = nh
            .advertise::<tf2_msgs::TFMessage>(&tf_static, 1, true)
            .await
            .map_err(|e| node_error(&format!("advertising {tf_static}"), e))?;
        let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
        let stamp =
            roslibrust::codegen::integral_types::Time { secs: now.as_secs() as _, nsecs: now.subsec_nanos() as _ };
        if let Err(e) = publisher.publish(&super::publish::head_mount_tf(mount, &stamp)).await {
            tracing::warn!("publishing the calibration on {tf_static} failed: {e}");
        }
        tracing::info!(
            "the camera is on the head: people in base_link from {} (HeadYaw, HeadPitch); Head -> camera_link on {tf_static}",
            t.joint_states
        );
        static_tf = Some(publisher);
    }
    let mut outputs = Outputs::new(nh.clone(), topics.clone()).await?;
    tracing::info!(
        "listening on {} and {} ({:?} depth); publishing {}, {}, {}, {}",
        topics.input.colour,
        topics.input.depth,
        opts.ros.depth_mode,
        topics.fov,
        topics.tracked,
        topics.markers,
        topics.tf
    );

    let (tx, mut rx) = mpsc::unbounded_channel::<Published>();
    let mut frames = FrameProcessor::new(
        &opts.ros,
        opts.params.clone(),
        opts.frame.clone(),
        opts.depth_scale,
        topics.input.clone(),
        detector,
    );
    if accel.is_some() {
        frames = frames.level_by_accel(&opts.level_frame_id);
    }
    let worker =
        Worker { frames, topics: topics.clone(), camera_timeout_s: opts.ros.camera_timeout_s, once: Once::default() };
    let worker_shared = shared.clone();
    let worker_thread = std::thread::Builder::new()
        .name("perception".into())
        .spawn(move || worker.run(worker_shared, tx))
        .map_err(|e| Error::runtime("starting the perception thread", e.to_string()))?;

    let period = Duration::from_secs_f64(opts.ros.status_period_s);
    let mut next_status = Instant::now() + period;
    let (mut window, mut whole) = (Span::new(&shared.counters), Span::new(&shared.counters));
    whole.start = started;
    let mut people = 0;
    let mut head = None;
    let mut next_check = Instant::now() + MASTER_CHECK;
    let mut next_tick = Instant::now();
    let mut master_lost = false;
    let mut fatal: Option<Error> = None;
    while !stopping() {
        if Instant::now() >= next_check {
            next_check = Instant::now() + MASTER_CHECK;
            match check_master(&nh, &topics.fov).await {
                MasterState::Knows => {
                    if master_lost {
                        tracing::info!("the ROS master at {} answers again", opts.master_uri);
                    }
                    master_lost = false;
                }
                MasterState::Silent(e) => {
                    if !master_lost {
                        tracing::warn!(
                            "the ROS master at {} does not answer ({e}); connected subscribers still get people",
                            opts.master_uri
                        );
                    }
                    master_lost = true;
                }
                MasterState::Forgot => {
                    fatal = Some(
                        Error::runtime(
                            format!("the ROS master at {}", opts.master_uri),
                            format!("it restarted and no longer knows {} (a ROS 1 master forgets its nodes)", opts.names.node),
                        )
                        .with_hint("pepper-kit stops so that systemd (Restart=on-failure) starts it again and it registers anew"),
                    );
                    break;
                }
            }
        }
        match tokio::time::timeout(Duration::from_millis(50), rx.recv()).await {
            Ok(Some(p)) => {
                outputs.publish(&p.messages).await;
                window.add(&p);
                whole.add(&p);
                people = p.people;
                head = p.head;
            }
            Ok(None) => break,
            Err(_) => {}
        }
        if Instant::now() >= next_tick {
            next_tick = Instant::now() + TICK;
            on_tick(&Totals {
                frames_in: shared.counters.colour.load(Ordering::Relaxed),
                frames_processed: whole.processed,
                drops: shared.inbox().0.dropped,
                people: people as u32,
            });
        }
        if Instant::now() >= next_status {
            next_status += period;
            let s = window.status(&whole, &shared, people, &naoqi, &head);
            window = Span::new(&shared.counters);
            tracing::info!(
                "in {:.1}/{:.1} Hz (colour/depth), processed {:.1} Hz, {} dropped, {} refused, latency {} ms (network {} ms), {} tracked",
                s.colour_hz,
                s.depth_hz,
                s.processed_hz,
                s.frames_dropped,
                s.messages_refused,
                s.latency_ms_mean.map_or("-".into(), |v| format!("{v:.1}")),
                s.network_ms_mean.map_or("-".into(), |v| format!("{v:.1}")),
                s.people_tracked
            );
            on_status(&s);
        }
    }
    tracing::info!("stopping");
    shared.stop.store(true, Ordering::Relaxed);
    shared.ready.notify_all();
    let _ = tokio::task::spawn_blocking(move || worker_thread.join()).await;
    for t in tasks {
        t.abort();
    }
    watcher.abort();
    let last = whole.status(&whole, &shared, people, &naoqi, &head);
    drop(outputs);
    drop(static_tf);
    drop(nh);
    match fatal {
        Some(e) => Err(e),
        None => Ok(last),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_naoqi_prefix_is_found_not_assumed() {
        let new = ["/rosout", "/naoqi_driver/camera/front/image_raw", "/joint_states"];
        let old = ["/pepper_robot/sonar/front", "/tf"];
        assert_eq!(naoqi_prefix(new).as_deref(), Some("/naoqi_driver"));
        assert_eq!(naoqi_prefix(old).as_deref(), Some("/pepper_robot"));
        // The RealSense's own topics are not the robot's.
        assert_eq!(naoqi_prefix(["/camera/color/image_raw", "/camera/depth/image_rect_raw"]), None);
    }
}
