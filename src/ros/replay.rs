//! The bag replay behind `pepper-kit perceive --bag`: the live node's pipeline on a recorded
//! ROS1 bag, offline and deterministic.
//!
//! The camera topics of the `[ros]` settings are resolved in the root namespace
//! (`/camera/color/image_raw`, ...) and read in bag-time order. Every image goes into a
//! [`Pairer`] (the live node's), and after each image the complete pair, if any, goes through
//! the same [`FrameProcessor`] as `pepper-kit run`, so a bag gives the people the live node
//! would have published. Calibration messages (camera_info, the latched extrinsics) replace
//! the previous ones as they come.
//!
//! With an output bag, every input message is copied (same connections: topic, type, MD5 sum,
//! definition, callerid, latching) and each processed frame's messages are added on the live
//! node's output topics, stamped at the bag time of the colour image they came from, with our
//! generated types' MD5 sums and full definitions. The [`BagWriter`] writes a temporary file
//! renamed into place at the end, so a failed replay leaves an existing output untouched.
//!
//! With a calibration in `Head`, the bag's `/joint_states` (`ros.joint_states_topic`) are read
//! first, all of them, and each pair's camera pose in `base_link` comes from the head's angles
//! interpolated at the colour image's stamp (the live node, which cannot wait for later
//! samples, extrapolates from the newest ones instead). A bag without that topic gives a head
//! taken as still (zero angles, or `--head-still`), said on stderr and in every frame's
//! `"head"`. The output bag then also holds the calibration `Head -> camera_link` on the
//! latched `/tf_static`, written once with the first frame's outputs, as `run` publishes it.
//!
//! Bad input never panics: a missing topic is named with the bag's image topics and a hint, a
//! message that does not decode is named by topic and time, and a frame the pipeline refuses
//! (a wrong encoding, no camera_info yet) is said once per kind and counted; when no frame at
//! all could be processed, the first refusal is the error.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use roslibrust::RosMessageType;
use serde::Serialize;

use super::frame::{Camera, Detect, FrameProcessor, Processed, Refusal};
use super::image::stamp_secs;
use super::msgs::{realsense2_camera, sensor_msgs};
use super::names::RosNames;
use super::node::{Topics, levelling_accel_topic};
use super::publish::FrameMessages;
use super::publish::head_mount_tf;
use super::settings::{DepthMode, RosSettings};
use super::sync::Pairer;
use crate::bag::{Bag, BagWriter, RawMessage, Time};
use crate::error::{Error, Result};
use crate::perception::frames::OutputFrame;
use crate::perception::head::HeadJoints;
use crate::perception::joints::{HeadSource, JointBuffer, head_from_joint_state};
use crate::perception::pipeline::PerceiveParams;

/// Everything a replay needs besides the bag and the network.
#[derive(Clone, Debug)]
pub struct ReplayOptions {
    pub ros: RosSettings,
    pub params: PerceiveParams,
    pub frame: OutputFrame,
    /// The name of the frame levelled by a recorded accelerometer (`frame.level_frame_id`).
    pub level_frame_id: String,
    /// Metres per unit of 16UC1 depth.
    pub depth_scale: f32,
    /// Write the input and the output topics into this bag.
    pub out_bag: Option<PathBuf>,
    /// A frame on the head, in a bag without joints: the head's angles (zero when unset).
    pub head_still: Option<HeadJoints>,
    /// An image farther than this from the nearest joint sample is refused, seconds.
    pub joints_tolerance_s: f64,
}

/// A kind of refusal: its first text and how often it happened.
#[derive(Clone, Debug, Serialize)]
pub struct RefusalCount {
    pub kind: String,
    pub text: String,
    pub count: u64,
}

/// The counts of a replay.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ReplaySummary {
    pub colour_messages: u64,
    pub depth_messages: u64,
    pub pairs_processed: u64,
    /// Images never processed: superseded in the pairer or without a partner within the slop.
    pub frames_dropped: u64,
    /// Pairs the pipeline refused (wrong encoding, no camera_info yet, ...).
    pub messages_refused: u64,
    pub refusals: Vec<RefusalCount>,
    /// The output bag and the messages written into it (input copies and outputs).
    pub out_bag: Option<PathBuf>,
    pub messages_written: u64,
    /// With a calibration in Head: the head joint samples read and the ones skipped.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joint_states: Option<JointsRead>,
}

/// The head joints of a bag.
#[derive(Clone, Debug, Default, Serialize)]
pub struct JointsRead {
    pub topic: String,
    pub samples: usize,
    /// Messages without HeadYaw/HeadPitch, out of the URDF's ranges or going back in time.
    pub skipped: u64,
    /// Where the angles came from (the topic, or `still (why)`).
    pub source: String,
}

/// Reads the bag's head joints: the source of every frame's angles, and what was read.
fn bag_joints(bag: &Bag, topic: &str, opts: &ReplayOptions) -> Result<(HeadSource, JointsRead)> {
    let mut read = JointsRead { topic: topic.to_string(), ..Default::default() };
    let listed = bag.connections().iter().any(|c| c.topic == topic);
    if !listed || bag.messages(&[topic]).next().is_none() {
        let joints = opts.head_still.unwrap_or_default();
        tracing::warn!(
            "{} has no {topic}: the head is taken as still at yaw {:.1}, pitch {:.1} degrees (people in base_link are wrong wherever it moved; set ros.joint_states_topic if the joints are on another topic)",
            bag.path().display(),
            joints.yaw.to_degrees(),
            joints.pitch.to_degrees()
        );
        let reason = format!("no {topic} in the bag");
        read.source = format!("still ({reason})");
        return Ok((HeadSource::Still { joints, reason }, read));
    }
    if opts.head_still.is_some() {
        return Err(Error::usage(format!("--head-still and the bag's {topic} both give the head's angles"))
            .with_hint("drop --head-still to follow the recorded joints"));
    }
    let mut buffer = JointBuffer::new(opts.joints_tolerance_s, f64::INFINITY);
    let mut first: Option<String> = None;
    for m in bag.messages(&[topic]) {
        let m = m?;
        let js: sensor_msgs::JointState = decode(bag, &m)?;
        let filed = head_from_joint_state(&js.name, &js.position)
            .and_then(|j| buffer.push(stamp_secs(&js.header), j).map_err(|e| e.to_string()));
        if let Err(e) = filed {
            read.skipped += 1;
            if first.is_none() {
                let text = format!("{topic} at {}: {e}", show_time(m.time));
                tracing::warn!("{text} (skipped; said once, counted)");
                first = Some(text);
            }
        }
    }
    if buffer.is_empty() {
        return Err(Error::input(
            bag.path(),
            format!("none of the {} messages on {topic} gives the head's angles: {}", read.skipped, first.unwrap_or_default()),
        )
        .with_hint("set ros.joint_states_topic to the robot's joint states (naoqi_driver's /joint_states), or drop the calibration in Head"));
    }
    read.samples = buffer.len();
    read.source = topic.to_string();
    Ok((HeadSource::Joints { name: topic.to_string(), buffer }, read))
}

/// The settings key of each input topic, for hints.
fn settings_key(ros: &RosSettings, which: &str) -> &'static str {
    match which {
        "colour" => "ros.color_topic",
        "colour_info" => "ros.color_info_topic",
        "depth" if ros.depth_mode == DepthMode::Aligned => "ros.aligned_depth_topic",
        "depth" => "ros.depth_topic",
        "depth_info" => "ros.depth_info_topic",
        _ => "ros.extrinsics_topic",
    }
}

/// The error for a topic the bag does not have.
fn missing_topic(bag: &Bag, ros: &RosSettings, names: &RosNames, which: &str, topic: &str) -> Error {
    let images: Vec<&str> = bag
        .connections()
        .iter()
        .filter(|c| c.msg_type.ends_with("sensor_msgs/Image") || c.msg_type.ends_with("sensor_msgs/CompressedImage"))
        .map(|c| c.topic.as_str())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let has = |t: &str| bag.connections().iter().any(|c| c.topic == names.resolve(t));
    let listed = if images.is_empty() { "none".to_string() } else { images.join(", ") };
    let mut hint = String::new();
    if which == "depth" && ros.depth_mode == DepthMode::Aligned && has(&ros.depth_topic) {
        hint.push_str(&format!(
            "the bag has unaligned depth on {}: try --depth-mode unaligned; ",
            names.resolve(&ros.depth_topic)
        ));
    } else if which == "depth" && ros.depth_mode == DepthMode::Unaligned && has(&ros.aligned_depth_topic) {
        hint.push_str(&format!(
            "the bag has aligned depth on {}: try --depth-mode aligned; ",
            names.resolve(&ros.aligned_depth_topic)
        ));
    }
    hint.push_str(&format!(
        "{}set {} in the settings file ([ros] section) to the bag's topic (`pepper-kit bag info` lists them)",
        if hint.is_empty() { "" } else { "or " },
        settings_key(ros, which)
    ));
    Error::input(bag.path(), format!("the bag has no topic {topic} (its image topics: {listed})")).with_hint(hint)
}

fn show_time(t: Time) -> String {
    format!("{}.{:09}", t.secs, t.nsecs)
}

/// Decodes a bag message (its bytes have no length prefix).
fn decode<T: RosMessageType>(bag: &Bag, m: &RawMessage) -> Result<T> {
    roslibrust_serde_rosmsg::from_slice_known_length::<T>(&m.data, m.data.len() as u32).map_err(|e| {
        let stored = bag.connection(m.conn_id).map_or("?", |c| c.msg_type.as_str());
        Error::input(
            bag.path(),
            format!(
                "the message on {} at {} ({} bytes, type {stored}) does not decode as {}: {e}",
                m.topic,
                show_time(m.time),
                m.data.len(),
                T::DESCRIPTION.ros_type_name
            ),
        )
        .with_hint("the topic holds another message type, or the bag is damaged (`pepper-kit bag info FILE`)")
    })
}

/// Serialises a message for a bag (without the 4-byte length `to_vec` puts first).
pub fn encode<T: RosMessageType>(msg: &T) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    roslibrust_serde_rosmsg::to_writer_skip_length(&mut out, msg)
        .map_err(|e| Error::runtime(format!("serialising a {}", T::DESCRIPTION.ros_type_name), e.to_string()))?;
    Ok(out)
}

/// The output bag: the input connections copied, the output connections added as needed.
struct OutBag {
    writer: BagWriter,
    /// Input connection id to output connection id.
    copies: HashMap<u32, u32>,
    /// Output topic to its connection.
    outputs: HashMap<String, u32>,
    callerid: String,
    written: u64,
}

impl OutBag {
    fn create(path: &Path, input: &Bag, callerid: &str) -> Result<OutBag> {
        let mut writer = BagWriter::create(path)?;
        let mut copies = HashMap::new();
        for c in input.connections() {
            let id = writer.add_connection(&c.topic, &c.msg_type, &c.md5sum, &c.message_definition);
            writer.set_publisher(id, c.callerid.as_deref(), c.latching)?;
            copies.insert(c.id, id);
        }
        Ok(OutBag { writer, copies, outputs: HashMap::new(), callerid: callerid.to_string(), written: 0 })
    }

    fn copy(&mut self, m: &RawMessage) -> Result<()> {
        let Some(&id) = self.copies.get(&m.conn_id) else {
            return Err(Error::runtime("copying the bag", format!("connection {} is not in the index", m.conn_id)));
        };
        self.written += 1;
        self.writer.write(id, m.time, &m.data)
    }

    fn put<T: RosMessageType>(&mut self, topic: &str, time: Time, msg: &T) -> Result<()> {
        self.put_as(topic, time, msg, false)
    }

    /// [`OutBag::put`] on a latched connection when `latching` (a new topic's first message).
    fn put_as<T: RosMessageType>(&mut self, topic: &str, time: Time, msg: &T, latching: bool) -> Result<()> {
        let id = match self.outputs.get(topic) {
            Some(&id) => id,
            None => {
                let d = T::DESCRIPTION;
                let id = self.writer.add_connection(topic, d.ros_type_name, d.md5sum, d.definition);
                self.writer.set_publisher(id, Some(&self.callerid), latching)?;
                self.outputs.insert(topic.to_string(), id);
                id
            }
        };
        self.written += 1;
        self.writer.write(id, time, &encode(msg)?)
    }

    /// One frame's messages, as the live node publishes them (TF only when it has frames).
    fn frame(&mut self, topics: &Topics, time: Time, m: &FrameMessages) -> Result<()> {
        self.put(&topics.fov, time, &m.fov)?;
        self.put(&topics.tracked, time, &m.tracked)?;
        for (id, skeleton, position) in &m.bodies {
            self.put(&format!("{}/{id}/skeleton2d", topics.bodies), time, skeleton)?;
            self.put(&format!("{}/{id}/position", topics.bodies), time, position)?;
        }
        if !m.tf.transforms.is_empty() {
            self.put(&topics.tf, time, &m.tf)?;
        }
        self.put(&topics.markers, time, &m.markers)?;
        self.put(&topics.turned_away, time, &m.turned_away)
    }
}

/// Whether two paths name the same existing file.
fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
        _ => false,
    }
}

/// An image waiting for its partner, with its bag time.
type Held = (Time, sensor_msgs::Image);

/// Replays `path` through the pipeline, calling `on_frame` with each processed frame.
pub fn replay(
    path: &Path,
    opts: &ReplayOptions,
    detector: Box<dyn Detect>,
    on_frame: &mut dyn FnMut(&Processed),
) -> Result<ReplaySummary> {
    if let Some(out) = &opts.out_bag
        && same_file(path, out)
    {
        return Err(Error::usage(format!("--out-bag {} is the input bag", out.display()))
            .with_hint("write the output to another file"));
    }
    let bag = Bag::open(path)?;
    let names = RosNames::from_args(&[], None, &opts.ros.node_name)?;
    let topics = Topics::new(&opts.ros, &names);
    let input = &topics.input;
    let mut wanted = vec![("colour", &input.colour), ("colour_info", &input.colour_info), ("depth", &input.depth)];
    if opts.ros.depth_mode == DepthMode::Unaligned {
        wanted.extend([("depth_info", &input.depth_info), ("extrinsics", &input.extrinsics)]);
    }
    for (which, topic) in &wanted {
        if !bag.connections().iter().any(|c| &c.topic == *topic) {
            return Err(missing_topic(&bag, &opts.ros, &names, which, topic));
        }
    }

    let mut frames = FrameProcessor::new(
        &opts.ros,
        opts.params.clone(),
        opts.frame.clone(),
        opts.depth_scale,
        input.clone(),
        detector,
    );
    // A recorded accelerometer levels the output frame when nothing else places the camera.
    let accel = levelling_accel_topic(&opts.ros, &opts.frame, &names)
        .filter(|t| bag.connections().iter().any(|c| &c.topic == t));
    if let Some(t) = &accel {
        frames = frames.level_by_accel(&opts.level_frame_id);
        wanted.push(("accel", t));
    }
    let mut out = match &opts.out_bag {
        Some(p) => Some(OutBag::create(p, &bag, &names.node)?),
        None => None,
    };
    // Everything when copying into an output bag, else only the camera topics.
    let read: Vec<&str> = if out.is_some() { Vec::new() } else { wanted.iter().map(|(_, t)| t.as_str()).collect() };

    let mut pairer: Pairer<Held, Held> = Pairer::new(opts.ros.sync_slop_s, 4);
    let mut camera = Camera::default();
    let mut summary = ReplaySummary::default();
    if opts.frame.is_on_head() {
        let (source, read) = bag_joints(&bag, &input.joint_states, opts)?;
        camera.head = Some(source);
        summary.joint_states = Some(read);
    }
    // The calibration on /tf_static, written with the first frame's outputs.
    let mut tf_static = opts.frame.head_mount.as_ref();
    let mut refusals: Vec<RefusalCount> = Vec::new();
    for m in bag.messages(&read) {
        let m = m?;
        if let Some(o) = out.as_mut() {
            o.copy(&m)?;
        }
        let topic = m.topic.as_str();
        if topic == input.colour || topic == input.depth {
            let image: sensor_msgs::Image = decode(&bag, &m)?;
            let stamp = stamp_secs(&image.header);
            if topic == input.colour {
                summary.colour_messages += 1;
                pairer.push_colour(stamp, (m.time, image));
            } else {
                summary.depth_messages += 1;
                pairer.push_depth(stamp, (m.time, image));
            }
            let Some((_, (colour_time, colour), (_, depth))) = pairer.take() else { continue };
            match frames.process(&colour, &depth, &camera) {
                Ok(p) => {
                    summary.pairs_processed += 1;
                    if let Some(o) = out.as_mut() {
                        if let Some(mount) = tf_static.take() {
                            let tf = head_mount_tf(mount, &colour.header.stamp);
                            o.put_as(&topics.tf_static, colour_time, &tf, true)?;
                        }
                        o.frame(&topics, colour_time, &p.messages)?;
                    }
                    on_frame(&p);
                }
                Err(Refusal { kind, text }) => {
                    summary.messages_refused += 1;
                    match refusals.iter_mut().find(|r| r.kind == kind) {
                        Some(r) => r.count += 1,
                        None => {
                            tracing::warn!("{text} (at {}; said once, counted)", show_time(colour_time));
                            refusals.push(RefusalCount { kind: kind.to_string(), text, count: 1 });
                        }
                    }
                }
            }
        } else if topic == input.colour_info {
            camera.colour_info = Some(decode(&bag, &m)?);
        } else if accel.as_deref() == Some(topic) {
            camera.add_accel(&decode::<sensor_msgs::Imu>(&bag, &m)?);
        } else if opts.ros.depth_mode == DepthMode::Unaligned && topic == input.depth_info {
            camera.depth_info = Some(decode(&bag, &m)?);
        } else if opts.ros.depth_mode == DepthMode::Unaligned && topic == input.extrinsics {
            camera.extrinsics = Some(decode::<realsense2_camera::Extrinsics>(&bag, &m)?);
        }
    }
    let (c, d) = pairer.pending();
    summary.frames_dropped = pairer.dropped + (c + d) as u64;
    summary.refusals = refusals;
    if summary.pairs_processed == 0 {
        let reason = match summary.refusals.first() {
            Some(r) => format!("no frame could be processed: {} ({} pairs refused)", r.text, summary.messages_refused),
            None => format!(
                "no frame could be processed: {} colour and {} depth images on {} and {}, none paired within ros.sync_slop_s = {} s",
                summary.colour_messages, summary.depth_messages, input.colour, input.depth, opts.ros.sync_slop_s
            ),
        };
        return Err(Error::input(bag.path(), reason));
    }
    if let Some(o) = out {
        summary.messages_written = o.written;
        summary.out_bag = Some(o.writer.finish()?);
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::msgs::hri_msgs;

    #[test]
    fn bag_bytes_have_no_length_prefix_and_round_trip() {
        let msg = hri_msgs::IdsList { ids: vec!["b1".into(), "b22".into()], ..Default::default() };
        let bytes = encode(&msg).unwrap();
        // `to_vec` frames a message for TCPROS, with its length first; a bag record does not.
        let framed = roslibrust_serde_rosmsg::to_vec(&msg).unwrap();
        assert_eq!(&framed[4..], &bytes[..]);
        assert_eq!(u32::from_le_bytes(framed[..4].try_into().unwrap()) as usize, bytes.len());
        let back: hri_msgs::IdsList =
            roslibrust_serde_rosmsg::from_slice_known_length(&bytes, bytes.len() as u32).unwrap();
        assert_eq!(back, msg);
        // One byte short does not decode.
        assert!(
            roslibrust_serde_rosmsg::from_slice_known_length::<hri_msgs::IdsList>(
                &bytes[..bytes.len() - 1],
                bytes.len() as u32 - 1
            )
            .is_err()
        );
    }
}
