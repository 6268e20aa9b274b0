//! `pepper-kit model check --host` (the deployed runtime's own check on the device) and
//! `model build` (the TensorRT engine on a device, see [`crate::engine::build`]): the
//! technician's side of `model`.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use super::connect::{self, ConnectArgs};
use super::{ModelArgs, Output, parse_size};
use crate::config::{Provider, Settings};
use crate::engine::build::{BuildPlan, BuildReport, build, refusal};
use crate::engine::drift::Tolerance;
use crate::engine::key::Precision;
use crate::error::{Error, Result};
use crate::perception::model::{Detector, InputShape, PoseModel};
use crate::remote::{DEFAULT_TIMEOUT, RunOptions};

/// The reference images of the drift check: the two sample photos and a recorded frame.
pub const REFERENCE_IMAGES: [&str; 3] =
    ["tests/data/images/bus.jpg", "tests/data/images/zidane.jpg", "tests/data/ros-sample/color/000000.jpg"];

/// The camera frame the runtime's input shape is made for (the D435i's colour stream).
pub const CAMERA_FRAME: [u32; 2] = [1280, 720];

#[derive(Debug, clap::Args)]
pub struct BuildArgs {
    /// The pose model (.onnx).
    #[arg(value_name = "MODEL.onnx")]
    pub model: PathBuf,
    #[command(flatten)]
    pub connect: ConnectArgs,
    /// Engine precision (INT8 needs --calib-cache).
    #[arg(long, value_enum, default_value_t = Precision::Fp16)]
    pub precision: Precision,
    /// INT8 calibration cache (TensorRT's calibration table) for --precision int8.
    #[arg(long, value_name = "FILE")]
    pub calib_cache: Option<PathBuf>,
    /// TensorRT builder workspace in MiB (halved and retried when the build runs out of memory).
    #[arg(long, value_name = "MiB", default_value_t = 2048)]
    pub workspace: u64,
    /// The engine's input WIDTHxHEIGHT [default: a static model's own; a dynamic model's
    /// rectangle for a 1280x720 frame in detect.imgsz: 640x384].
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub imgsz: Option<[u32; 2]>,
    /// Refuse the engine when trtexec measures fewer inferences per second (the camera's rate).
    #[arg(long, value_name = "N", default_value_t = 30.0)]
    pub require_fps: f64,
    /// The nvpmodel mode the device must be in while the engine is timed [default:
    /// jetson.configured_mode of the kit, 7W].
    #[arg(long, value_name = "NAME")]
    pub power_mode: Option<String>,
    /// Kit description file [default: ./kit.toml, else the built-in kit].
    #[arg(long, value_name = "FILE")]
    pub kit: Option<PathBuf>,
    /// Reference images of the drift check [default: the two sample photos and a recorded frame].
    #[arg(long = "reference", value_name = "IMAGE")]
    pub references: Vec<PathBuf>,
    /// Drift tolerance: smallest box IoU of a matched person.
    #[arg(long, default_value_t = Tolerance::default().min_iou)]
    pub min_iou: f32,
    /// Drift tolerance: largest move of a confident keypoint, px.
    #[arg(long, default_value_t = Tolerance::default().max_keypoint_px)]
    pub max_keypoint_px: f32,
    /// Drift tolerance: mean move of the confident keypoints, px.
    #[arg(long, default_value_t = Tolerance::default().mean_keypoint_px)]
    pub mean_keypoint_px: f32,
    /// Drift tolerance: largest change of a matched person's score.
    #[arg(long, default_value_t = Tolerance::default().max_score_change)]
    pub max_score_change: f32,
    /// ONNX Runtime library of this machine, for the reference detections [default: searched].
    #[arg(long, value_name = "FILE")]
    pub onnxruntime_lib: Option<PathBuf>,
}

fn provider_flag(p: Provider) -> String {
    p.to_string().to_lowercase()
}

/// Runs the deployed pepper-kit's `model check --json --require-provider` on the device.
pub(in crate::cli) fn check_remote(
    connect: &ConnectArgs,
    path: Option<&Path>,
    model: &ModelArgs,
    settings: &Settings,
    out: &Output,
) -> Result<()> {
    let (name, conn) = one_host(connect, settings)?;
    let mut target = conn()?;
    let provider = model.provider.unwrap_or(Provider::Tensorrt);
    let mut argv: Vec<String> = [crate::engine::DEVICE_BINARY, "model", "check", "--json", "--require-provider"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    argv.extend(["--provider".into(), provider_flag(provider)]);
    if let Some(p) = path {
        argv.push(p.display().to_string());
    }
    let o = target.exec(&argv, RunOptions::timeout(DEFAULT_TIMEOUT))?;
    let last = String::from_utf8_lossy(&o.stdout)
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str::<serde_json::Value>(l).ok());
    let Some(mut answer) = last else {
        let hint = if o.status == 127 {
            "deploy the runtime first (`pepper-kit deploy --host H`)"
        } else {
            "check the deployed pepper-kit on the device"
        };
        return Err(Error::runtime(
            format!("{} on {name}", crate::engine::DEVICE_BINARY),
            format!("gave no answer (exit {}):\n{}", o.status, o.tail(8)),
        )
        .with_hint(hint));
    };
    answer["host"] = serde_json::Value::String(name.clone());
    out.record(&answer);
    if o.success() {
        let m = &answer["model"];
        out.text(format!(
            "{name}: {} loads with {} (available: {})",
            m["path"].as_str().unwrap_or("?"),
            m["provider"].as_str().unwrap_or("?"),
            answer["available"]
                .as_array()
                .map(|a| a.iter().filter_map(|v| v.as_str()).collect::<Vec<_>>().join(", "))
                .unwrap_or_default()
        ));
        return Ok(());
    }
    let what = answer["error"].as_str().unwrap_or("the check failed").to_string();
    let hint = answer["hint"].as_str().map(str::to_string);
    let e = match o.status {
        1 => Error::CheckFailed(format!("{name}: {what}")),
        2 => Error::usage(format!("{name}: {what}")),
        _ => Error::runtime(name, what),
    };
    Err(match hint {
        Some(h) => e.with_hint(h),
        None => e,
    })
}

fn one_host(connect: &ConnectArgs, settings: &Settings) -> Result<(String, connect::Connector)> {
    if connect.hosts.len() != 1 {
        return Err(Error::usage("give exactly one --host (the Jetson)"));
    }
    Ok(connect.targets(settings)?.pop().expect("one host"))
}

/// The engine's input: a static model's own size; else `--imgsz`, or the rectangle a camera
/// frame gets in `detect.imgsz` (640x384 for 1280x720 in 640x640).
pub fn engine_input(static_size: Option<[u32; 2]>, imgsz: Option<[u32; 2]>, bound: [u32; 2]) -> Result<[u32; 2]> {
    match (static_size, imgsz) {
        (Some(s), Some(i)) if s != i => Err(Error::usage(format!(
            "the model's input is fixed at {}x{}; --imgsz {}x{} cannot change it",
            s[0], s[1], i[0], i[1]
        ))),
        (Some(s), _) => Ok(s),
        (None, Some([w, h])) if w == 0 || h == 0 || w % 32 != 0 || h % 32 != 0 => {
            Err(Error::usage(format!("--imgsz {w}x{h} is not a multiple of the stride 32")))
        }
        (None, Some(i)) => Ok(i),
        (None, None) => {
            let lb = InputShape::Rect { bound, stride: 32 }.letterbox(CAMERA_FRAME[0], CAMERA_FRAME[1]);
            Ok([lb.dst_w, lb.dst_h])
        }
    }
}

/// A file name that needs no quoting anywhere on the device.
fn plain_file_name(name: &str) -> bool {
    !name.is_empty()
        && !name.starts_with(['.', '-'])
        && name.chars().all(|c| c.is_ascii_alphanumeric() || "._-".contains(c))
}

fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// Everything the device needs, prepared here: the model's bytes and hash, its input, and
/// this machine's ONNX Runtime (CPU) detections of the reference images, the drift check's truth.
fn plan(args: &BuildArgs, settings: &mut Settings) -> Result<BuildPlan> {
    if args.precision == Precision::Int8 && args.calib_cache.is_none() {
        return Err(Error::usage("--precision int8 needs --calib-cache FILE (a TensorRT calibration table)")
            .with_hint("without one, INT8 scales are guesses and the engine's detections are meaningless"));
    }
    if args.workspace < crate::engine::build::MIN_WORKSPACE_MIB {
        return Err(Error::usage(format!(
            "--workspace {} MiB is below {} MiB",
            args.workspace,
            crate::engine::build::MIN_WORKSPACE_MIB
        )));
    }
    let model_bytes = read(&args.model)?;
    let model_name = args
        .model
        .file_name()
        .and_then(|n| n.to_str())
        .filter(|n| plain_file_name(n))
        .ok_or_else(|| Error::input(&args.model, "the file name must be plain letters, digits, '.', '-' or '_'"))?
        .to_string();
    let mut rt = settings.onnxruntime.clone();
    rt.provider = Provider::Cpu;
    if let Some(l) = &args.onnxruntime_lib {
        rt.library = Some(l.clone());
    }
    // Load once at the configured bound to learn whether the input is dynamic, then at the engine's.
    let probe = PoseModel::load(&args.model, &rt, settings.detect.imgsz)?;
    let static_size = (!probe.info.dynamic).then_some(probe.info.input_size);
    let input = engine_input(static_size, args.imgsz, settings.detect.imgsz)?;
    let (input_name, dynamic) = (probe.info.input_name.clone(), probe.info.dynamic);
    drop(probe);
    let model = PoseModel::load(&args.model, &rt, input)?;
    let mut detector = Detector::with_shape(model, settings.detect.decode_params(), InputShape::Fixed(input));
    let paths: Vec<PathBuf> = if args.references.is_empty() {
        REFERENCE_IMAGES.iter().map(|p| crate::config::resolve_data_path(Path::new(p))).collect()
    } else {
        args.references.clone()
    };
    let mut references = Vec::new();
    let mut reference_people = Vec::new();
    for p in &paths {
        let img = super::images::read_rgb(p)?;
        reference_people.push(detector.detect(&img)?);
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("image.jpg").to_string();
        references.push((name, read(p)?));
    }
    let calib_cache = args.calib_cache.as_deref().map(read).transpose()?;
    let power_mode = crate::kit::Kit::power_mode(args.power_mode.as_deref(), args.kit.as_deref())?;
    use sha2::Digest;
    Ok(BuildPlan {
        model_name,
        model_sha256: crate::flash::image::hex(&sha2::Sha256::digest(&model_bytes)),
        model: model_bytes,
        input_name,
        dynamic,
        input,
        precision: args.precision,
        calib_cache,
        workspace_mib: args.workspace,
        require_fps: args.require_fps,
        power_mode,
        tolerance: Tolerance {
            min_iou: args.min_iou,
            max_keypoint_px: args.max_keypoint_px,
            mean_keypoint_px: args.mean_keypoint_px,
            max_score_change: args.max_score_change,
            ..Tolerance::default()
        },
        references,
        reference_people,
    })
}

fn spinner(out: &Output) -> indicatif::ProgressBar {
    if out.json || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new_spinner();
    pb.set_style(indicatif::ProgressStyle::with_template("{spinner} {elapsed_precise} {wide_msg}").expect("template"));
    pb.enable_steady_tick(std::time::Duration::from_millis(200));
    pb
}

pub(in crate::cli) fn build_cmd(args: BuildArgs, settings: &mut Settings, out: &Output) -> Result<()> {
    let plan = plan(&args, settings)?;
    let (_, conn) = one_host(&args.connect, settings)?;
    let mut host = connect::host(conn)?;
    let pb = spinner(out);
    let verbose = tracing::enabled!(tracing::Level::INFO);
    let started = std::time::Instant::now();
    let report = build(&mut host, &plan, &mut |line: &str| {
        // For CI: every stage and build-log line as a progress event, before the report.
        let elapsed_s = (started.elapsed().as_secs_f64() * 10.0).round() / 10.0;
        out.record(&serde_json::json!({"event": "progress", "elapsed_s": elapsed_s, "text": line}));
        if verbose {
            pb.println(line);
        }
        pb.set_message(line.to_string());
    });
    pb.finish_and_clear();
    let report = report?;
    out.record(&report);
    out.text(summary(&report));
    if report.status == "refused" {
        return Err(Error::CheckFailed(refusal(&report)));
    }
    Ok(())
}

fn summary(r: &BuildReport) -> String {
    let mut s = format!(
        "{}: engine {} {} (TensorRT {}, L4T {}, {}){}",
        r.host,
        &r.key[..16],
        r.status,
        r.tensorrt,
        r.l4t,
        r.gpu,
        if r.activated { ", now active" } else { "" }
    );
    for note in &r.retries {
        s += &format!("\n  {note}");
    }
    if let Some(t) = &r.trtexec {
        let ms = |v: Option<f64>| v.map(|v| format!("{v:.2}")).unwrap_or_else(|| "n/a".into());
        let l = &t.latency_ms;
        s += &format!(
            "\n  trtexec: {:.1} qps in power mode {} (required {:.1}); latency ms min {} mean {} median {} p90 {} p95 {} p99 {}; GPU compute mean {} ms",
            t.throughput_qps,
            r.power_mode.as_deref().unwrap_or("unknown"),
            r.require_fps,
            ms(l.min),
            ms(l.mean),
            ms(l.median),
            ms(l.p90),
            ms(l.p95),
            ms(l.p99),
            ms(t.gpu_compute_ms.mean)
        );
    }
    if let Some(d) = &r.drift {
        let f = |v: Option<f32>| v.map(|v| format!("{v:.2}")).unwrap_or_else(|| "n/a".into());
        s += &format!(
            "\n  drift on {} images: {} of {} people matched, {} lost, {} added; min IoU {}, keypoints max {} px mean {} px, score change max {}",
            d.images,
            d.matched,
            d.people_onnx,
            d.lost,
            d.added,
            f(d.min_iou),
            f(d.max_keypoint_px),
            f(d.mean_keypoint_px),
            f(d.max_score_change)
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dynamic_model_gets_the_camera_frames_rectangle() {
        // 1280x720 into 640x640: scale 0.5, 640x360, padded to the next multiple of 32: 640x384.
        assert_eq!(engine_input(None, None, [640, 640]).unwrap(), [640, 384]);
        assert_eq!(engine_input(None, Some([480, 288]), [640, 640]).unwrap(), [480, 288]);
        assert_eq!(engine_input(Some([640, 640]), None, [640, 640]).unwrap(), [640, 640]);
        assert!(engine_input(Some([640, 640]), Some([640, 384]), [640, 640]).is_err());
        assert!(engine_input(None, Some([650, 384]), [640, 640]).is_err());
    }
}
