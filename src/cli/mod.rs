//! The command line: one `Commands` enum whose variants hold each subcommand's arguments,
//! global options (`--json`, `-v`, `--config`) flattened in, and `main`, which runs a command
//! and maps its outcome to the documented exit code (0 ok, 1 check failed, 2 usage or input
//! error, 3 environment or runtime failure). With `--json`, results are JSON lines on stdout
//! and a failure is also reported there as `{"error": ..., "hint": ..., "exit_code": ...}`.

mod bag_cmd;
mod config_cmd;
mod detect;
#[cfg(feature = "host")]
mod host;
pub(crate) mod images;
mod model_cmd;
mod output;
mod perceive;
mod ros_cmd;
mod run_cmd;
pub mod sequence;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};

use crate::config::{Provider, Settings};
use crate::error::{Error, Result};
pub use output::Output;

/// Build, bring up and run the Jetson perception kit for SoftBank's Pepper robot.
#[derive(Debug, Parser)]
#[command(name = "pepper-kit", version, about, propagate_version = true)]
pub struct Cli {
    #[command(flatten)]
    pub global: GlobalArgs,
    #[command(subcommand)]
    pub command: Commands,
}

/// Options every command takes.
#[derive(Debug, Args)]
pub struct GlobalArgs {
    /// Machine-readable output: JSON lines on stdout.
    #[arg(long, global = true)]
    pub json: bool,
    /// More log output on stderr (-v info, -vv debug, -vvv trace).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    /// Settings file (default: $PEPPER_KIT_CONFIG, ./pepper-kit.toml, ~/.config/pepper-kit/config.toml).
    #[arg(long, global = true, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
pub enum Commands {
    /// Detect people and their 17 keypoints in images.
    Detect(detect::DetectArgs),
    /// Run the perception runtime offline on a recording (3D, orientation, tracking, field of view).
    Perceive(perceive::PerceiveArgs),
    /// Run the perception runtime live as a ROS node: camera in, people out (ROS4HRI, people_det_msgs, TF, RViz markers).
    Run(run_cmd::RunArgs),
    /// Check a pose model.
    #[command(subcommand)]
    Model(model_cmd::ModelCommand),
    /// Show the effective settings.
    #[command(subcommand)]
    Config(config_cmd::ConfigCommand),
    /// ROS1 bag files: summarise one.
    #[command(subcommand)]
    Bag(bag_cmd::BagCommand),
    /// ROS topics: their rates (`ros hz`).
    #[command(subcommand)]
    Ros(ros_cmd::RosCommand),
    /// The technician's commands (not in the robot's binary).
    #[cfg(feature = "host")]
    #[command(flatten)]
    Host(host::HostCommands),
}

/// Options of every command that runs the pose model.
#[derive(Debug, Args, Clone)]
pub struct ModelArgs {
    /// The pose model (.onnx) [default: detect.model, models/yolo11n-pose-dynamic.onnx].
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Execution provider; falls back to CPU with a warning when unavailable [default: onnxruntime.provider].
    #[arg(long, value_enum)]
    pub provider: Option<Provider>,
    /// Input size WIDTHxHEIGHT for models with a dynamic input: the bound each image is scaled into, padded only to the next multiple of 32 (detect.rect) [default: detect.imgsz].
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub imgsz: Option<[u32; 2]>,
    /// Keep people scored above this [default: detect.conf, 0.25].
    #[arg(long)]
    pub conf: Option<f32>,
    /// NMS IoU threshold [default: detect.iou, 0.7].
    #[arg(long)]
    pub iou: Option<f32>,
    /// ONNX Runtime library (libonnxruntime.so) [default: ORT_DYLIB_PATH, onnxruntime.library, searched].
    #[arg(long, value_name = "FILE")]
    pub onnxruntime_lib: Option<PathBuf>,
    /// Fail when the provider is not available instead of falling back [default: onnxruntime.require_provider].
    #[arg(long)]
    pub require_provider: bool,
    /// TensorRT: keep built engines in this folder [default: onnxruntime.tensorrt.engine_cache].
    #[arg(long, value_name = "DIR")]
    pub engine_cache: Option<PathBuf>,
    /// TensorRT: build the engine in this precision [default: fp16 (onnxruntime.tensorrt.fp16/int8)].
    #[arg(long, value_enum, value_name = "PRECISION")]
    pub trt_precision: Option<crate::config::Precision>,
    /// TensorRT: the INT8 calibration table's file name, in the engine cache folder.
    #[arg(long, value_name = "NAME")]
    pub trt_calib_table: Option<String>,
    /// TensorRT: the builder's workspace in MiB [default: onnxruntime.tensorrt.workspace_mib].
    #[arg(long, value_name = "MIB")]
    pub trt_workspace_mib: Option<usize>,
    /// TensorRT: the dynamic input's one profile, NAME:1x3xHxW [default: onnxruntime.tensorrt.profile_shape].
    #[arg(long, value_name = "SHAPE")]
    pub trt_profile: Option<String>,
}

pub(crate) fn parse_size(s: &str) -> std::result::Result<[u32; 2], String> {
    let (w, h) = s.split_once(['x', 'X', ',']).ok_or_else(|| format!("'{s}' is not WIDTHxHEIGHT"))?;
    let parse = |v: &str| v.trim().parse::<u32>().map_err(|_| format!("'{v}' is not a whole number"));
    Ok([parse(w)?, parse(h)?])
}

impl ModelArgs {
    /// Applies the flags on top of the settings file.
    pub fn apply(&self, settings: &mut Settings) -> Result<()> {
        if let Some(m) = &self.model {
            settings.detect.model = m.clone();
        }
        if let Some(p) = self.provider {
            settings.onnxruntime.provider = p;
        }
        if let Some(s) = self.imgsz {
            settings.detect.imgsz = s;
        }
        if let Some(c) = self.conf {
            settings.detect.conf = c;
        }
        if let Some(i) = self.iou {
            settings.detect.iou = i;
        }
        if let Some(l) = &self.onnxruntime_lib {
            settings.onnxruntime.library = Some(l.clone());
        }
        let rt = &mut settings.onnxruntime;
        rt.require_provider |= self.require_provider;
        let trt = &mut rt.tensorrt;
        if let Some(dir) = &self.engine_cache {
            trt.engine_cache = Some(dir.clone());
        }
        if let Some(p) = self.trt_precision {
            trt.int8 = p == crate::config::Precision::Int8;
            trt.fp16 = true;
        }
        if let Some(t) = &self.trt_calib_table {
            trt.int8_calibration_table = Some(t.clone());
        }
        if let Some(w) = self.trt_workspace_mib {
            trt.workspace_mib = Some(w);
        }
        if let Some(p) = &self.trt_profile {
            trt.profile_shape = Some(p.clone());
        }
        settings.validate().map_err(Error::usage)
    }

    /// Loads the detector the settings describe.
    pub fn detector(&self, settings: &mut Settings) -> Result<crate::perception::model::Detector> {
        self.apply(settings)?;
        let path = crate::config::resolve_data_path(&settings.detect.model);
        let model = crate::perception::model::PoseModel::load(&path, &settings.onnxruntime, settings.detect.imgsz)?;
        let shape = crate::perception::model::InputShape::for_model(&model.info, settings.detect.rect);
        Ok(crate::perception::model::Detector::with_shape(model, settings.detect.decode_params(), shape))
    }
}

fn init_logging(verbose: u8) {
    let default = match verbose {
        0 => "warn",
        1 => "info",
        2 => "debug",
        _ => "trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_env("PEPPER_KIT_LOG").unwrap_or_else(|_| {
        // roslibrust speaks through `log`: its warnings (a subscriber refused for a wrong MD5
        // sum, a lost connection) are shown, and with -vv which subscriber lags and loses messages.
        tracing_subscriber::EnvFilter::new(format!(
            "pepper_kit={default},ort={},roslibrust_ros1={}",
            if verbose > 2 { "debug" } else { "error" },
            if verbose > 1 { "debug" } else { "warn" }
        ))
    });
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        // Colours only on a terminal: a journal or a log file gets plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    let out = Output::new(cli.global.json);
    let mut settings = Settings::load(cli.global.config.as_deref())?;
    match cli.command {
        Commands::Detect(args) => detect::run(args, &mut settings, &out),
        Commands::Perceive(args) => perceive::run(args, &mut settings, &out),
        Commands::Run(args) => run_cmd::run(args, &mut settings, &out),
        Commands::Model(cmd) => model_cmd::run(cmd, &mut settings, &out),
        Commands::Config(cmd) => config_cmd::run(cmd, &settings, &out),
        Commands::Bag(cmd) => bag_cmd::run(cmd, &settings, &out),
        Commands::Ros(cmd) => ros_cmd::run(cmd, &out),
        #[cfg(feature = "host")]
        Commands::Host(cmd) => host::run(cmd, &settings, &out),
    }
}

/// The binary's entry point.
pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    init_logging(cli.global.verbose);
    let json = cli.global.json;
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            Output::new(json).error(&e);
            ExitCode::from(e.exit_code())
        }
    }
}
