//! `pepper-kit bag info`: a ROS1 bag's summary, like `rosbag info`; `pepper-kit bag
//! from-frames`: a frame folder as a bag of the RealSense topics.

use std::path::PathBuf;

use clap::{Args, Subcommand};

use super::Output;
use crate::bag::{Bag, BagInfo, info};
use crate::config::Settings;
use crate::error::{Error, Result};
use crate::ros::from_frames::{FromFrames, write};

#[derive(Debug, Subcommand)]
pub enum BagCommand {
    /// Summarise a ROS1 bag (format 2.0): time span, size, compression, topics with types and counts.
    Info(InfoArgs),
    /// Write a frame folder (camera_info.yaml, color/, depth/, stamps) as a bag of realsense2_camera's topics.
    FromFrames(FromFramesArgs),
}

#[derive(Debug, Args)]
pub struct FromFramesArgs {
    /// Frame folder: camera_info.yaml, color/NNNNNN.jpg (or .png), depth/NNNNNN.png (or .pfm), aligned to colour.
    #[arg(value_name = "DIR")]
    pub frames: PathBuf,
    /// The bag to write (replaced only once complete).
    #[arg(value_name = "OUT.bag")]
    pub out: PathBuf,
    /// Write the frames this many times over (a one-frame sample becomes a stream).
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
    /// Frames per second of the bag's stamps.
    #[arg(long, default_value_t = 15.0)]
    pub fps: f64,
    /// Topic prefix, as realsense2_camera's `camera` argument.
    #[arg(long, default_value = "/camera")]
    pub prefix: String,
    /// Depth as 32FC1 metres instead of 16UC1 millimetres.
    #[arg(long)]
    pub float_depth: bool,
    /// Metres per unit of 16-bit depth PNGs [default: lift.depth_scale, 0.001].
    #[arg(long)]
    pub depth_scale: Option<f32>,
}

#[derive(Debug, Args)]
pub struct InfoArgs {
    /// The bag file.
    #[arg(value_name = "FILE.bag")]
    pub bag: PathBuf,
}

pub fn run(cmd: BagCommand, settings: &Settings, out: &Output) -> Result<()> {
    match cmd {
        BagCommand::Info(args) => {
            let i = info(&Bag::open(&args.bag)?);
            out.record(&i);
            out.text(text(&i));
        }
        BagCommand::FromFrames(args) => {
            if !(args.fps.is_finite() && args.fps > 0.0) || args.repeat == 0 {
                return Err(Error::usage("--fps must be positive and --repeat at least 1"));
            }
            if !crate::ros::names::is_legal(&args.prefix) {
                return Err(Error::usage(format!("--prefix {:?} is not a legal ROS name", args.prefix)));
            }
            let folder = crate::recording::FrameFolder::open(&args.frames, args.fps)?;
            let start = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs() as f64)
                .unwrap_or(0.0);
            let opts = FromFrames {
                prefix: args.prefix,
                repeat: args.repeat,
                fps: args.fps,
                start,
                float_depth: args.float_depth,
            };
            let scale = args.depth_scale.unwrap_or(settings.lift.depth_scale);
            let n = write(&folder, &args.out, &opts, scale)?;
            out.record(&serde_json::json!({"bag": args.out, "frames": n, "fps": opts.fps}));
            out.text(format!("{}: {n} frames at {} fps", args.out.display(), opts.fps));
        }
    }
    Ok(())
}

fn size(bytes: u64) -> String {
    const UNITS: [&str; 4] = ["KiB", "MiB", "GiB", "TiB"];
    let mut v = bytes as f64;
    let mut unit = "bytes";
    for u in UNITS {
        if v < 1024.0 {
            break;
        }
        v /= 1024.0;
        unit = u;
    }
    if unit == "bytes" { format!("{bytes} bytes") } else { format!("{v:.1} {unit}") }
}

fn text(i: &BagInfo) -> String {
    let when = |t: Option<f64>| t.map(|t| format!("{t:.6}")).unwrap_or_else(|| "-".into());
    let mut s = format!(
        "path:        {}\nversion:     {}\nduration:    {:.3} s\nstart:       {}\nend:         {}\nsize:        {}\nmessages:    {}\nchunks:      {}\n",
        i.path,
        i.version,
        i.duration,
        when(i.start),
        when(i.end),
        size(i.size),
        i.messages,
        i.chunks
    );
    for (n, c) in i.compression.iter().enumerate() {
        let ratio = if c.uncompressed > 0 { 100.0 * c.compressed as f64 / c.uncompressed as f64 } else { 100.0 };
        s.push_str(&format!(
            "{:<13}{} [{}/{} chunks; {:.0} %] {} -> {}\n",
            if n == 0 { "compression:" } else { "" },
            c.name,
            c.chunks,
            i.chunks,
            ratio,
            size(c.uncompressed),
            size(c.compressed)
        ));
    }
    let width = i.topics.iter().map(|t| t.topic.len()).max().unwrap_or(5).max(5);
    let twidth = i.topics.iter().map(|t| t.msg_type.len()).max().unwrap_or(4).max(4);
    s.push_str(&format!("\n{:<width$}  {:<twidth$}  {:>8}  {:>5}  md5sum\n", "topic", "type", "messages", "conns"));
    for t in &i.topics {
        s.push_str(&format!(
            "{:<width$}  {:<twidth$}  {:>8}  {:>5}  {}\n",
            t.topic, t.msg_type, t.messages, t.connections, t.md5sum
        ));
    }
    s.trim_end().to_string()
}
