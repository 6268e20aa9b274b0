//! `model check --host` and `model build` against the simulated Jetson (tests/jetson-sim) over
//! the real loopback sshd: the deployed runtime is this machine's real binary (behind the sim's
//! TensorRT stand-in, tests/jetson-sim/device/pepper-kit) with the real CPU ONNX Runtime in
//! /opt/pepper-kit/.venv; trtexec is the simulated one of the release's TensorRT.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use sha2::{Digest, Sha256};

use super::common::{code, json_lines, root, stderr};
use super::sshd::{JetPack, Sshd};

/// A simulated Jetson with pepper-kit deployed and its venv's (CPU) ONNX Runtime.
struct Device {
    sshd: Sshd,
    known_hosts: PathBuf,
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

impl Device {
    fn new(jetpack: JetPack) -> Device {
        let sshd = Sshd::jetpack(jetpack);
        let kit = sshd.path("opt/pepper-kit");
        let bin = kit.join("releases/0.1.0-00000000/bin");
        std::fs::create_dir_all(&bin).unwrap();
        let exe = Path::new(env!("CARGO_BIN_EXE_pepper-kit"));
        if std::fs::hard_link(exe, bin.join("pepper-kit.real")).is_err() {
            std::fs::copy(exe, bin.join("pepper-kit.real")).unwrap();
        }
        std::fs::copy(root().join("tests/jetson-sim/device/pepper-kit"), bin.join("pepper-kit")).unwrap();
        std::os::unix::fs::symlink("releases/0.1.0-00000000", kit.join("current")).unwrap();
        // The venv's onnxruntime package: this machine's CPU build (the one tests/setup.sh installs).
        let python = if jetpack == JetPack::Five { "python3.8" } else { "python3.10" };
        let site = kit.join(".venv/lib").join(python).join("site-packages/onnxruntime");
        std::fs::create_dir_all(&site).unwrap();
        let capi = std::fs::read_dir(root().join(".venv/lib"))
            .unwrap()
            .map(|e| e.unwrap().path().join("site-packages/onnxruntime/capi"))
            .find(|p| p.is_dir())
            .expect("run tests/setup.sh: .venv has no onnxruntime");
        std::os::unix::fs::symlink(capi, site.join("capi")).unwrap();
        std::fs::create_dir_all(kit.join("models")).unwrap();
        std::fs::copy(model(), kit.join("models/yolo11n-pose-dynamic.onnx")).unwrap();
        // Provisioned: in the kit's power mode.
        sshd.set_power_mode(jetpack.kit_mode_id());
        let known_hosts = sshd.trusted_known_hosts();
        Device { sshd, known_hosts }
    }

    /// The TensorRT provider becomes available (an onnxruntime-gpu build installed).
    fn with_tensorrt(self) -> Device {
        self.switch("ort-tensorrt", "1");
        self
    }

    fn switch(&self, name: &str, value: &str) {
        std::fs::write(self.sshd.sim_state(name), value).unwrap();
    }

    fn pepper_kit(&self, args: &[&str]) -> Output {
        let mut a: Vec<String> = args.iter().map(|s| s.to_string()).collect();
        a.extend(self.sshd.flags(&self.known_hosts));
        Command::new(env!("CARGO_BIN_EXE_pepper-kit"))
            .args(&a)
            .current_dir(root())
            .env_remove("PEPPER_KIT_CONFIG")
            .output()
            .unwrap()
    }

    fn build(&self, extra: &[&str]) -> Output {
        let mut args = vec!["model", "build", "models/yolo11n-pose-dynamic.onnx", "--json"];
        args.extend_from_slice(extra);
        self.pepper_kit(&args)
    }

    fn calls(&self) -> String {
        std::fs::read_to_string(self.sshd.sim_state("calls.log")).unwrap_or_default()
    }

    fn kit(&self, rel: &str) -> PathBuf {
        self.sshd.path("opt/pepper-kit").join(rel)
    }

    fn active(&self) -> Option<String> {
        std::fs::read_link(self.kit("engines/active")).ok().map(|p| p.display().to_string())
    }
}

fn model() -> PathBuf {
    root().join("models/yolo11n-pose-dynamic.onnx")
}

fn last(o: &Output) -> serde_json::Value {
    json_lines(o).pop().unwrap_or_else(|| panic!("no JSON: {}", stderr(o)))
}

/// The build report of a `model build --json` (before the error line of a refusal).
fn report(o: &Output) -> serde_json::Value {
    json_lines(o).into_iter().find(|v| v.get("status").is_some()).unwrap_or_else(|| panic!("no report: {}", stderr(o)))
}

/// The key computed here, by hand: SHA-256 over the sorted, compact JSON of the shared format.
fn expected_key(tensorrt: &str, l4t: &str, precision: &str, input: [u32; 2]) -> String {
    let model_sha = hex(&Sha256::digest(std::fs::read(model()).unwrap()));
    let canonical = format!(
        "{{\"gpu\":\"Orin (nvgpu)\",\"input\":[{},{}],\"l4t\":\"{l4t}\",\"model_sha256\":\"{model_sha}\",\"precision\":\"{precision}\",\"tensorrt\":\"{tensorrt}\"}}",
        input[0], input[1]
    );
    hex(&Sha256::digest(canonical.as_bytes()))
}

#[test]
fn model_check_on_the_device_refuses_tensorrt_the_onnx_runtime_lacks() {
    let dev = Device::new(JetPack::Six);
    let m = "/opt/pepper-kit/models/yolo11n-pose-dynamic.onnx";
    let o = dev.pepper_kit(&["model", "check", "--json", "--provider", "tensorrt", m]);
    assert_eq!(code(&o), 1, "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("TensorRT was asked for") && err.contains("only CPU"), "{err}");
    // The real CPU ONNX Runtime of the venv loads the model with the CPU provider.
    let o = dev.pepper_kit(&["model", "check", "--json", "--provider", "cpu", m]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let v = last(&o);
    assert_eq!(v["available"], serde_json::json!(["cpu"]));
    assert_eq!(v["model"]["provider"], "cpu");
    assert!(v["model"]["onnxruntime_library"].as_str().unwrap().starts_with("/opt/pepper-kit/.venv/"), "{v}");
    // Mutation: with a TensorRT-capable build the same request passes.
    let dev = dev.with_tensorrt();
    let o = dev.pepper_kit(&["model", "check", "--json", "--provider", "tensorrt", m]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert_eq!(last(&o)["model"]["provider"], "tensorrt");
}

#[test]
fn a_second_build_with_the_same_inputs_is_unchanged_and_builds_nothing() {
    let dev = Device::new(JetPack::Six).with_tensorrt();
    let o = dev.build(&[]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let r = last(&o);
    let key = expected_key("10.3.0", "36.4.3", "fp16", [640, 384]);
    assert_eq!(r["status"], "built");
    assert_eq!(r["key"], key.as_str());
    assert_eq!(r["model_uploaded"], false, "the device already had the same model");
    // With --json, the stages and trtexec's log come as progress events before the report.
    let progress: Vec<String> = json_lines(&o)
        .into_iter()
        .filter(|v| v["event"] == "progress")
        .map(|v| v["text"].as_str().unwrap_or_default().to_string())
        .collect();
    for stage in ["reading the device's facts", "timing with trtexec (TensorRT 10.3.0)"] {
        assert!(progress.iter().any(|t| t == stage), "no progress event {stage:?}: {progress:?}");
    }
    assert!(progress.iter().any(|t| t.contains("Throughput")), "trtexec's log is not streamed: {progress:?}");
    let dir = dev.kit(&format!("engines/{}", &key[..16]));
    let meta: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("engine.json")).unwrap()).unwrap();
    assert_eq!(meta["key"], key.as_str());
    assert_eq!((meta["tensorrt"].as_str(), meta["l4t"].as_str()), (Some("10.3.0"), Some("36.4.3")));
    assert_eq!(meta["input"], serde_json::json!([640, 384]));
    assert_eq!(meta["workspace_mib"], 2048);
    assert_eq!((meta["power_mode"].as_str(), r["power_mode"].as_str()), (Some("7W"), Some("7W")));
    // The simulated trtexec's default 61.3 qps, parsed from its summary.
    assert_eq!(meta["trtexec"]["throughput_qps"], 61.3);
    assert!(meta["trtexec"]["latency_ms"]["p95"].as_f64().unwrap() > 0.0);
    // The device's detections are the same network on the same images: no drift at all.
    assert_eq!(meta["drift"]["lost"], 0);
    assert_eq!(meta["drift"]["max_keypoint_px"], 0.0);
    assert!(meta["drift"]["people_onnx"].as_u64().unwrap() >= 6, "{meta}");
    assert!(
        dir.join("TensorrtExecutionProvider_TRTKernel_graph_main_graph_5986799580881147499_0_0_fp16_sm87.engine")
            .is_file()
    );
    assert!(dir.join("trtexec.engine").is_file());
    assert_eq!(dev.active().as_deref(), Some(&key[..16]));
    let calls = dev.calls();
    assert!(
        calls.contains("--memPoolSize=workspace:2048") && calls.contains("--optShapes=images:1x3x384x640"),
        "{calls}"
    );

    let before = calls.len();
    let o = dev.build(&[]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let r = last(&o);
    assert_eq!(r["status"], "unchanged");
    assert_eq!(r["model_uploaded"], false);
    let new_calls = &dev.calls()[before..];
    assert!(!new_calls.contains("trtexec") && !new_calls.contains("pepper-kit detect"), "{new_calls}");
}

#[test]
fn jetpack_5_builds_with_tensorrt_8_5_and_uploads_a_missing_model() {
    let dev = Device::new(JetPack::Five).with_tensorrt();
    std::fs::remove_file(dev.kit("models/yolo11n-pose-dynamic.onnx")).unwrap();
    let o = dev.build(&[]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let r = last(&o);
    assert_eq!(r["key"], expected_key("8.5.2", "35.5.0", "fp16", [640, 384]).as_str());
    assert_eq!(r["model_uploaded"], true);
    assert_eq!(std::fs::read(dev.kit("models/yolo11n-pose-dynamic.onnx")).unwrap(), std::fs::read(model()).unwrap());
}

#[test]
fn a_device_in_another_power_mode_is_refused_before_anything_is_built() {
    // MAXN_SUPER, JetPack 6.2's default: throughput measured there says nothing about 7W.
    let dev = Device::new(JetPack::Six).with_tensorrt();
    dev.sshd.set_power_mode("2");
    let o = dev.build(&[]);
    assert_eq!(code(&o), 1, "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("runs in power mode MAXN_SUPER (2), not 7W") && err.contains("sudo nvpmodel -m 3"), "{err}");
    assert!(!dev.calls().contains("trtexec"), "{}", dev.calls());
    assert_eq!(dev.active(), None);
    // Timing another mode on purpose: --power-mode names it, and the report says which.
    let o = dev.build(&["--power-mode", "MAXN_SUPER"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert_eq!(last(&o)["power_mode"], "MAXN_SUPER");
}

#[test]
fn out_of_memory_retries_with_a_smaller_workspace() {
    let dev = Device::new(JetPack::Six).with_tensorrt();
    dev.switch("trt-oom-above", "1024");
    let o = dev.build(&[]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let r = last(&o);
    assert_eq!(r["workspace_mib"], 1024);
    let retries = r["retries"].as_array().unwrap();
    assert_eq!(retries.len(), 1, "{r}");
    assert!(retries[0].as_str().unwrap().contains("out of memory with a 2048 MiB workspace; retrying with 1024 MiB"));
    assert!(dev.calls().contains("--memPoolSize=workspace:1024"));
}

#[test]
fn a_failing_trtexec_is_reported_with_its_log_tail_and_nothing_becomes_active() {
    let dev = Device::new(JetPack::Six).with_tensorrt();
    dev.switch("trt-fail", "Error[10]: Could not find any implementation for node /model.23/Concat.");
    let o = dev.pepper_kit(&["model", "build", "models/yolo11n-pose-dynamic.onnx"]);
    assert_eq!(code(&o), 3, "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("Could not find any implementation")
            && err.contains("&&&& FAILED TensorRT.trtexec [TensorRT v100300]"),
        "{err}"
    );
    assert_eq!(dev.active(), None);
    let engines: Vec<_> = std::fs::read_dir(dev.kit("engines")).unwrap().collect();
    assert!(engines.is_empty(), "the build folder was left behind: {engines:?}");
}

#[test]
fn an_engine_that_drifts_or_is_too_slow_is_refused_and_the_active_one_stays() {
    let dev = Device::new(JetPack::Six).with_tensorrt();
    let o = dev.build(&[]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let good = dev.active().unwrap();

    // Every keypoint 12 px off (the sim's FP16 drift): the amount is measured and named.
    dev.switch("trt-drift", "12");
    let o = dev.build(&["--imgsz", "640x640"]);
    assert_eq!(code(&o), 1, "{}", stderr(&o));
    let r = report(&o);
    assert_eq!(r["status"], "refused");
    assert!((r["drift"]["max_keypoint_px"].as_f64().unwrap() - 12.0).abs() < 1e-3, "{r}");
    assert!(stderr(&o).contains("a keypoint moved 12.0 px (tolerance 8.0 px)"), "{}", stderr(&o));
    assert_eq!(dev.active().as_deref(), Some(good.as_str()));
    // A looser tolerance accepts the same engine (the tolerance is what decides).
    let o = dev.build(&["--imgsz", "640x640", "--max-keypoint-px", "13", "--mean-keypoint-px", "13"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert_ne!(dev.active().as_deref(), Some(good.as_str()));

    // The best person of every image lost.
    dev.switch("trt-drift", "0 drop");
    let o = dev.build(&["--imgsz", "480x288"]);
    assert_eq!(code(&o), 1, "{}", stderr(&o));
    assert_eq!(report(&o)["drift"]["lost"], 3);

    // Too slow for the camera.
    std::fs::remove_file(dev.sshd.sim_state("trt-drift")).unwrap();
    dev.switch("trt-qps", "21.5");
    let o = dev.build(&["--imgsz", "320x192"]);
    assert_eq!(code(&o), 1, "{}", stderr(&o));
    assert!(stderr(&o).contains("trtexec measured 21.5 qps, below the required 30.0 fps"), "{}", stderr(&o));
}

#[test]
fn the_simulated_trtexec_takes_only_its_versions_flags() {
    for (jp, banner, workspace_ok) in
        [(JetPack::Six, "[TensorRT v100300]", false), (JetPack::Five, "[TensorRT v8502]", true)]
    {
        let dev = Device::new(jp);
        let mut host = dev.sshd.root_host();
        let m = "--onnx=/opt/pepper-kit/models/yolo11n-pose-dynamic.onnx";
        let o = host.run_root(&["/usr/src/tensorrt/bin/trtexec", m, "--workspace=2048"]).unwrap();
        let out = String::from_utf8_lossy(&o.stdout).to_string();
        assert!(out.contains(banner), "{out}");
        if workspace_ok {
            assert!(o.success() && out.contains("--workspace flag has been deprecated"), "{out}");
        } else {
            assert_eq!(o.status, 1);
            assert!(out.contains("[E] Unknown option: --workspace 2048") && out.contains("&&&& FAILED"), "{out}");
        }
        let o = host.run_root(&["/usr/src/tensorrt/bin/trtexec", m, "--builderOptimizationLevel=3"]).unwrap();
        assert_eq!(o.success(), !workspace_ok, "{}", String::from_utf8_lossy(&o.stdout));
        let o = host.run_root(&["/usr/src/tensorrt/bin/trtexec", "--onnx=/nope.onnx"]).unwrap();
        assert_eq!(o.status, 1);
        assert!(String::from_utf8_lossy(&o.stdout).contains("Failed to parse onnx file"));
    }
}
