//! `model build` on a device: the engine the runtime will use, built, measured, checked and
//! only then made active. Steps (root on the device, argument lists only):
//!
//! 1. the device's facts give the cache key's TensorRT, L4T and GPU; a set under
//!    `engines/<key16>` whose `engine.json` has the same inputs means "unchanged": nothing is
//!    uploaded or built;
//! 2. the model is uploaded to `/opt/pepper-kit/models/` unless the device's copy has the same
//!    SHA-256; the reference images go into a build folder `engines/.build-<key16>`;
//! 3. the deployed runtime runs the reference images once with ONNX Runtime's TensorRT provider
//!    and its engine cache in the build folder (what the runtime will load), at the runtime's
//!    input shape; its detections are kept for the drift check;
//! 4. trtexec builds and times the same model for an independent throughput figure;
//! 5. out of memory (an 8 GB Orin Nano), both retry with half the workspace, down to 256 MiB;
//! 6. the throughput must reach `--require-fps` and the drift check must pass; then
//!    `engine.json` is written, the folder renamed to `engines/<key16>` and `engines/active`
//!    switched atomically (a new link renamed over the old). Otherwise the build folder is
//!    removed and the previous active engine stays.

use serde::Serialize;

use super::drift::{DriftReport, Tolerance, compare};
use super::key::{EngineJson, KeyInputs, Precision, TrtexecFigures, key16};
use super::trtexec::{self, BuildRequest, TrtVersion};
use super::{DEVICE_BINARY, ENGINES_DIR, KIT_DIR, TRTEXEC};
use crate::error::{Error, Result};
use crate::perception::keypoints::Person2D;
use crate::recording::DetectionRecord;
use crate::remote::facts::Facts;
use crate::remote::sudo::{Host, show};
use crate::remote::{CommandOutput, RunOptions, StreamKind};

/// The smallest workspace an out-of-memory retry goes down to.
pub const MIN_WORKSPACE_MIB: u64 = 256;
/// A build can take many minutes on an Orin Nano.
const BUILD_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(3 * 3600);

/// What to build.
#[derive(Clone, Debug)]
pub struct BuildPlan {
    /// The model's file name and bytes.
    pub model_name: String,
    pub model: Vec<u8>,
    pub model_sha256: String,
    /// The input's name and whether it is dynamic (read on this machine).
    pub input_name: String,
    pub dynamic: bool,
    /// The engine's input `[width, height]`.
    pub input: [u32; 2],
    pub precision: Precision,
    /// The INT8 calibration cache, when given.
    pub calib_cache: Option<Vec<u8>>,
    pub workspace_mib: u64,
    pub require_fps: f64,
    /// The nvpmodel mode the engine must be timed in (the kit's `jetson.configured_mode`): a
    /// throughput measured in another mode says nothing about the one the robot runs in.
    pub power_mode: String,
    pub tolerance: Tolerance,
    /// Reference images (name, bytes) and this machine's ONNX Runtime detections of each.
    pub references: Vec<(String, Vec<u8>)>,
    pub reference_people: Vec<Vec<Person2D>>,
}

/// What happened.
#[derive(Clone, Debug, Serialize)]
pub struct BuildReport {
    pub host: String,
    /// `built`, `unchanged` or `refused`.
    pub status: String,
    pub key: String,
    pub engine_dir: String,
    pub model_uploaded: bool,
    pub activated: bool,
    pub workspace_mib: u64,
    pub retries: Vec<String>,
    pub require_fps: f64,
    pub trtexec: Option<TrtexecFigures>,
    pub drift: Option<DriftReport>,
    pub tensorrt: String,
    pub l4t: String,
    pub gpu: String,
    /// The nvpmodel mode trtexec timed the engine in (`nvpmodel -q`; an unchanged engine's
    /// from its engine.json).
    pub power_mode: Option<String>,
}

/// The GPU name of the key: the module family (all Orin modules share one GPU architecture,
/// sm_87; `nvidia-smi` on JetPack 6 names it `Orin (nvgpu)`).
pub fn gpu_name(model: &str) -> String {
    if model.contains("Orin") {
        "Orin (nvgpu)".into()
    } else if model.contains("Xavier") {
        "Xavier".into()
    } else {
        model.to_string()
    }
}

/// The key inputs of `plan` on a device with `facts`.
pub fn key_inputs(plan: &BuildPlan, facts: &Facts) -> Result<KeyInputs> {
    let jetson = facts.jetson.as_ref().ok_or_else(|| {
        Error::runtime(&facts.target, "not a Jetson (no /etc/nv_tegra_release)")
            .with_hint("TensorRT engines are built on the Jetson that runs them: pass its --host")
    })?;
    let trt = facts.tensorrt.as_deref().and_then(TrtVersion::parse).ok_or_else(|| {
        Error::runtime(&facts.target, "TensorRT is not installed (no tensorrt or libnvinfer package)")
            .with_hint("install JetPack's TensorRT: `pepper-kit provision --host ...` (apt-get install nvidia-jetpack)")
    })?;
    Ok(KeyInputs {
        model_sha256: plan.model_sha256.clone(),
        tensorrt: trt.to_string(),
        l4t: jetson.l4t.clone(),
        gpu: gpu_name(&jetson.model),
        precision: plan.precision,
        input: plan.input,
    })
}

fn check(host: &mut Host, argv: &[String], what: &str) -> Result<CommandOutput> {
    let out = host.exec_root(argv, RunOptions::timeout(crate::remote::DEFAULT_TIMEOUT))?;
    if !out.success() {
        return Err(Error::runtime(
            format!("{what} on {}", host.name()),
            format!("`{}` failed:\n{}", show(argv), out.tail(10)),
        ));
    }
    Ok(out)
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// Runs a long command as root, its output lines handed to `progress` as they come.
fn stream(host: &mut Host, argv: &[String], progress: &mut dyn FnMut(&str)) -> Result<CommandOutput> {
    let mut pending = String::new();
    let mut on_output = |_: StreamKind, chunk: &[u8]| {
        pending.push_str(&String::from_utf8_lossy(chunk));
        while let Some(n) = pending.find('\n') {
            let line: String = pending.drain(..=n).collect();
            progress(line.trim_end());
        }
    };
    host.exec_root(argv, RunOptions { timeout: Some(BUILD_TIMEOUT), stdin: None, on_output: Some(&mut on_output) })
}

/// Runs `attempt` with the workspace, halving it after an out-of-memory failure.
fn with_memory_retry(
    workspace: &mut u64,
    retries: &mut Vec<String>,
    what: &str,
    progress: &mut dyn FnMut(&str),
    mut attempt: impl FnMut(u64, &mut dyn FnMut(&str)) -> Result<CommandOutput>,
) -> Result<CommandOutput> {
    loop {
        let out = attempt(*workspace, progress)?;
        let log = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        if out.success() || !trtexec::out_of_memory(&log) || *workspace / 2 < MIN_WORKSPACE_MIB {
            return Ok(out);
        }
        let note = format!(
            "{what} ran out of memory with a {} MiB workspace; retrying with {} MiB",
            *workspace,
            *workspace / 2
        );
        progress(&note);
        retries.push(note);
        *workspace /= 2;
    }
}

/// The `engine.json` of `dir` on the device, when there is a readable one.
fn read_engine_json(host: &mut Host, dir: &str) -> Result<Option<EngineJson>> {
    Ok(host.read_root(&format!("{dir}/engine.json"))?.and_then(|b| serde_json::from_slice(&b).ok()))
}

/// Points `engines/active` at `key16`, atomically; true when it changed.
fn activate(host: &mut Host, key16: &str) -> Result<bool> {
    let active = format!("{ENGINES_DIR}/active");
    let now = host.run_root(&["readlink", &active])?.stdout_str();
    if now == key16 {
        return Ok(false);
    }
    host.replace_symlink(&active, key16)?;
    Ok(true)
}

fn sha256_on_device(host: &mut Host, path: &str) -> Result<Option<String>> {
    let out = host.run_root(&["sha256sum", "--", path])?;
    Ok(out.success().then(|| out.stdout_str().split_whitespace().next().unwrap_or_default().to_string()))
}

/// Builds (or finds) the engine of `plan` on `host`. A refused engine is reported with
/// `status: "refused"` (the caller turns that into exit 1).
pub fn build(host: &mut Host, plan: &BuildPlan, progress: &mut dyn FnMut(&str)) -> Result<BuildReport> {
    progress("reading the device's facts");
    let facts = Facts::gather(&mut *host.target)?;
    let inputs = key_inputs(plan, &facts)?;
    let version = TrtVersion::parse(&inputs.tensorrt).expect("checked by key_inputs");
    let key = inputs.key();
    let k16 = key16(&key).to_string();
    let final_dir = format!("{ENGINES_DIR}/{k16}");
    let mut report = BuildReport {
        host: host.name(),
        status: "unchanged".into(),
        key: key.clone(),
        engine_dir: final_dir.clone(),
        model_uploaded: false,
        activated: false,
        workspace_mib: plan.workspace_mib,
        retries: Vec::new(),
        require_fps: plan.require_fps,
        trtexec: None,
        drift: None,
        tensorrt: inputs.tensorrt.clone(),
        l4t: inputs.l4t.clone(),
        gpu: inputs.gpu.clone(),
        power_mode: facts.jetson.as_ref().and_then(|j| j.power_mode.as_ref()).map(|m| m.name.clone()),
    };
    if let Some(existing) = read_engine_json(host, &final_dir)?.filter(|e| e.matches(&inputs)) {
        report.workspace_mib = existing.workspace_mib;
        report.trtexec = Some(existing.trtexec);
        report.drift = Some(existing.drift);
        report.power_mode = existing.power_mode;
        report.activated = activate(host, &k16)?;
        return Ok(report);
    }
    if report.power_mode.as_deref() != Some(plan.power_mode.as_str()) {
        return Err(wrong_power_mode(&report.host, plan, &facts));
    }

    let models = format!("{KIT_DIR}/models");
    let model_path = format!("{models}/{}", plan.model_name);
    if sha256_on_device(host, &model_path)?.as_deref() != Some(plan.model_sha256.as_str()) {
        progress(&format!("uploading {} ({} bytes)", plan.model_name, plan.model.len()));
        host.write_root(&model_path, &plan.model, 0o644, "root", "root")?;
        report.model_uploaded = true;
    }
    let dir = format!("{ENGINES_DIR}/.build-{k16}");
    check(host, &strings(&["rm", "-rf", "--", &dir]), "clearing the build folder")?;
    check(host, &strings(&["mkdir", "-p", "--", &format!("{dir}/ref")]), "creating the build folder")?;
    let result = build_in(host, plan, version, &model_path, &dir, &mut report, progress);
    let accepted = match result {
        Ok(accepted) => accepted,
        Err(e) => {
            let _ = host.run_root(&["rm", "-rf", "--", &dir]);
            return Err(e);
        }
    };
    if !accepted {
        report.status = "refused".into();
        check(host, &strings(&["rm", "-rf", "--", &dir]), "removing the refused build")?;
        return Ok(report);
    }
    let meta = EngineJson {
        key: key.clone(),
        inputs,
        workspace_mib: report.workspace_mib,
        built_unix: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs_f64())
            .unwrap_or(0.0),
        trtexec: report.trtexec.clone().unwrap_or_default(),
        drift: report.drift.clone().unwrap_or_default(),
        power_mode: report.power_mode.clone(),
    };
    let json = serde_json::to_vec_pretty(&meta).expect("engine.json serialises");
    host.write_root(&format!("{dir}/engine.json"), &json, 0o644, "root", "root")?;
    check(host, &strings(&["rm", "-rf", "--", &final_dir]), "replacing a stale engine set")?;
    check(host, &strings(&["mv", "-T", "--", &dir, &final_dir]), "storing the engine set")?;
    report.status = "built".into();
    report.activated = activate(host, &k16)?;
    Ok(report)
}

/// The refusal to time an engine in a power mode other than the one it will run in, with the
/// command that sets the right one.
fn wrong_power_mode(host: &str, plan: &BuildPlan, facts: &Facts) -> Error {
    let j = facts.jetson.as_ref();
    let now = j
        .and_then(|j| j.power_mode.as_ref())
        .map(|m| format!("{} ({})", m.name, m.id))
        .unwrap_or_else(|| "unknown (nvpmodel -q printed none)".into());
    let fix = match j.and_then(|j| j.mode_id(&plan.power_mode)) {
        Some(id) => format!("`sudo nvpmodel -m {id}` (or `pepper-kit provision`), then build again"),
        None => format!("{} has no {} mode in /etc/nvpmodel.conf: pass --power-mode", host, plan.power_mode),
    };
    Error::CheckFailed(format!(
        "{host} runs in power mode {now}, not {}: the engine's throughput would be measured in the wrong mode; \
         nothing was built. Fix: {fix}",
        plan.power_mode
    ))
}

/// Steps 2-6 in the build folder; `Ok(false)` when the engine is refused.
fn build_in(
    host: &mut Host,
    plan: &BuildPlan,
    version: TrtVersion,
    model_path: &str,
    dir: &str,
    report: &mut BuildReport,
    progress: &mut dyn FnMut(&str),
) -> Result<bool> {
    let mut images = Vec::new();
    for (i, (name, bytes)) in plan.references.iter().enumerate() {
        let ext = std::path::Path::new(name).extension().and_then(|e| e.to_str()).unwrap_or("jpg");
        let path = format!("{dir}/ref/{i:02}.{ext}");
        host.write_root(&path, bytes, 0o644, "root", "root")?;
        images.push(path);
    }
    let calib = match &plan.calib_cache {
        Some(bytes) => {
            let path = format!("{dir}/calibration.cache");
            host.write_root(&path, bytes, 0o644, "root", "root")?;
            Some(path)
        }
        None => None,
    };
    // The runtime's settings for this run: a fixed input (no per-image rectangles), so every
    // reference image runs through the one engine the runtime will load.
    let toml = format!("[detect]\nrect = false\nimgsz = [{}, {}]\n", plan.input[0], plan.input[1]);
    let settings = format!("{dir}/build.toml");
    host.write_root(&settings, toml.as_bytes(), 0o644, "root", "root")?;

    progress(&format!(
        "building ONNX Runtime's TensorRT engine cache ({}, {}x{})",
        plan.precision, plan.input[0], plan.input[1]
    ));
    let mut workspace = plan.workspace_mib;
    let ort = with_memory_retry(
        &mut workspace,
        &mut report.retries,
        "ONNX Runtime's TensorRT build",
        progress,
        |w, progress| {
            let mut argv = strings(&[DEVICE_BINARY, "detect", "--json", "--config", &settings, "--model", model_path]);
            argv.extend(strings(&["--provider", "tensorrt", "--require-provider", "--engine-cache", dir]));
            argv.extend([
                "--trt-precision".to_string(),
                plan.precision.to_string(),
                "--trt-workspace-mib".into(),
                w.to_string(),
            ]);
            if plan.dynamic {
                argv.extend([
                    "--trt-profile".to_string(),
                    format!("{}:1x3x{}x{}", plan.input_name, plan.input[1], plan.input[0]),
                ]);
            }
            if calib.is_some() {
                argv.extend(strings(&["--trt-calib-table", "calibration.cache"]));
            }
            argv.extend(images.iter().cloned());
            stream(host, &argv, progress)
        },
    )?;
    if !ort.success() {
        return Err(Error::runtime(
            format!("the TensorRT engine build on {}", host.name()),
            format!("{DEVICE_BINARY} detect failed (exit {}):\n{}", ort.status, ort.tail(15)),
        )
        .with_hint("check ONNX Runtime on the device: `pepper-kit model check --host H --provider tensorrt`"));
    }
    let engine_people: Vec<Vec<Person2D>> = String::from_utf8_lossy(&ort.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<DetectionRecord>(l).ok())
        .map(|r| r.people)
        .collect();
    if engine_people.len() != plan.references.len() {
        return Err(Error::runtime(
            format!("the TensorRT engine run on {}", host.name()),
            format!(
                "{} of {} reference images gave detections:\n{}",
                engine_people.len(),
                plan.references.len(),
                ort.tail(10)
            ),
        ));
    }

    progress(&format!("timing with trtexec (TensorRT {version})"));
    let trt = with_memory_retry(&mut workspace, &mut report.retries, "trtexec", progress, |w, progress| {
        let req = BuildRequest {
            onnx: model_path.to_string(),
            engine: format!("{dir}/trtexec.engine"),
            timing_cache: format!("{dir}/trtexec.timing"),
            int8: plan.precision == Precision::Int8,
            calib: calib.clone(),
            workspace_mib: w,
            dynamic_input: plan.dynamic.then(|| (plan.input_name.clone(), plan.input)),
        };
        let mut argv = vec![TRTEXEC.to_string()];
        argv.extend(trtexec::argv(version, &req));
        stream(host, &argv, progress)
    })?;
    report.workspace_mib = workspace;
    if !trt.success() {
        return Err(Error::runtime(
            format!("trtexec on {}", host.name()),
            format!("failed (exit {}); its log ends:\n{}", trt.status, trt.tail(15)),
        )
        .with_hint("read the log's [E] lines; out of memory: close other programs or pass a smaller --workspace"));
    }
    let figures = trtexec::parse_summary(&String::from_utf8_lossy(&trt.stdout)).ok_or_else(|| {
        Error::runtime(
            format!("trtexec on {}", host.name()),
            format!("printed no performance summary:\n{}", trt.tail(10)),
        )
    })?;
    let fast_enough = figures.throughput_qps >= plan.require_fps;
    report.trtexec = Some(figures);
    let drift = compare(&plan.reference_people, &engine_people, &plan.tolerance);
    let drift_ok = drift.passed();
    report.drift = Some(drift);
    Ok(fast_enough && drift_ok)
}

/// Why a refused engine was refused, with the numbers.
pub fn refusal(report: &BuildReport) -> String {
    let mut why = Vec::new();
    if let Some(t) = report.trtexec.as_ref().filter(|t| t.throughput_qps < report.require_fps) {
        why.push(format!(
            "trtexec measured {:.1} qps, below the required {:.1} fps",
            t.throughput_qps, report.require_fps
        ));
    }
    if let Some(d) = report.drift.as_ref().filter(|d| !d.passed()) {
        why.push(format!("its detections drift from the ONNX model's: {}", d.problems.join("; ")));
    }
    format!("the engine was refused on {} ({}); the previous active engine stays", report.host, why.join("; "))
}
