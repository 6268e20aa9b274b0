//! `pepper-kit bag info`: a ROS1 bag's summary, like `rosbag info`.

use std::path::PathBuf;

use clap::{Args, Subcommand};

use super::Output;
use crate::bag::{Bag, BagInfo, info};
use crate::error::Result;

#[derive(Debug, Subcommand)]
pub enum BagCommand {
    /// Summarise a ROS1 bag (format 2.0): time span, size, compression, topics with types and counts.
    Info(InfoArgs),
}

#[derive(Debug, Args)]
pub struct InfoArgs {
    /// The bag file.
    #[arg(value_name = "FILE.bag")]
    pub bag: PathBuf,
}

pub fn run(cmd: BagCommand, out: &Output) -> Result<()> {
    let BagCommand::Info(args) = cmd;
    let i = info(&Bag::open(&args.bag)?);
    out.record(&i);
    out.text(text(&i));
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
