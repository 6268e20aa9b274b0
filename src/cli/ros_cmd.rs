//! `pepper-kit ros hz`: the rates of ROS topics as this machine receives them, like `rostopic
//! hz` for several topics at once and without Python. In the robot's binary: the doctor runs it
//! on the Jetson, next to the master and the camera, so that images never cross the network.

use std::time::Duration;

use clap::{Args, Subcommand};

use super::Output;
use crate::error::{Error, Result};
use crate::ros::rates;

#[derive(Debug, Subcommand)]
pub enum RosCommand {
    /// Listen to TOPICs (any message type) for a few seconds and print each one's rate.
    Hz(HzArgs),
}

#[derive(Debug, Args)]
pub struct HzArgs {
    /// The topics (a name without a leading '/' is global).
    #[arg(required = true, value_name = "TOPIC")]
    pub topics: Vec<String>,
    /// The ROS master [default: ROS_MASTER_URI, else http://localhost:11311].
    #[arg(long, value_name = "URI")]
    pub master: Option<String>,
    /// How long to listen.
    #[arg(long, value_name = "S", default_value_t = 5.0)]
    pub seconds: f64,
}

/// The longest listen: a rate needs seconds, not hours.
const MAX_SECONDS: f64 = 600.0;

pub fn run(cmd: RosCommand, out: &Output) -> Result<()> {
    let RosCommand::Hz(args) = cmd;
    if !(args.seconds > 0.0 && args.seconds <= MAX_SECONDS) {
        return Err(Error::usage(format!("--seconds {} is not in (0, {MAX_SECONDS}]", args.seconds)));
    }
    let master = args
        .master
        .or_else(|| std::env::var("ROS_MASTER_URI").ok().filter(|u| !u.is_empty()))
        .unwrap_or_else(|| "http://localhost:11311".to_string());
    let topics: Vec<String> = args.topics.iter().map(|t| rates::global(t)).collect();
    let measured = rates::measure(&master, &topics, Duration::from_secs_f64(args.seconds)).map_err(|e| {
        Error::runtime(format!("the ROS master at {master}"), e)
            .with_hint("is the master running (roscore, ros-master.service)? check --master and ROS_IP")
    })?;
    for r in &measured {
        out.record(r);
        out.text(match r.hz {
            Some(hz) => format!("{}: {hz:.1} Hz ({} messages in {} s)", r.topic, r.messages, args.seconds),
            None => format!("{}: {} messages in {} s", r.topic, r.messages, args.seconds),
        });
    }
    Ok(())
}
