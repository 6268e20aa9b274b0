//! `battery budget`, checked against the battery arithmetic worked out by hand from the kit's
//! values (hardware-facts.md and issue 11's plausible worst case), not with the code's formula.

use super::common::*;

fn budget(args: &[&str]) -> serde_json::Value {
    let mut all = vec!["--json", "battery", "budget"];
    all.extend(args);
    let o = run(&all);
    assert!(o.status.success(), "{}", stderr(&o));
    json_lines(&o).remove(0)
}

fn mode<'a>(v: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    v["modes"].as_array().unwrap().iter().find(|m| m["name"] == name).unwrap()
}

fn near(v: &serde_json::Value, want: f64, tol: f64) {
    let got = v.as_f64().unwrap();
    assert!((got - want).abs() <= tol, "got {got}, wanted {want} +- {tol}");
}

#[test]
fn nominal_and_worst_case_runtimes_match_the_hand_arithmetic() {
    let v = budget(&[]);
    assert_eq!(v["required_min"], 70.0);
    assert_eq!(v["configured_mode"], "7W");
    // Nominal: 2.2 Ah x 11.1 V x 0.8 = 19.54 Wh; 90 % converter.
    near(&v["nominal"]["usable_energy_wh"], 19.54, 0.01);
    // 7W, configured: 7.5 W + 1.5 W camera = 9 W: 19.54 x 0.9 / 9 x 60 = 117.2 min.
    near(&mode(&v, "7W")["nominal"]["runtime_min"], 117.2, 0.1);
    near(&v["nominal_runtime_min"], 117.2, 0.1);
    // Worst: 95 % of the label = 18.56 Wh; 85 % converter; 7.5 + 3.5 peak + 2 extras = 13 W:
    // 18.56 x 0.85 / 13 x 60 = 72.8 min, 4 % over the 70.
    near(&v["worst"]["usable_energy_wh"], 18.56, 0.01);
    near(&mode(&v, "7W")["worst"]["power_w"], 13.0, 1e-9);
    near(&v["worst_runtime_min"], 72.8, 0.1);
    assert_eq!(v["meets_requirement"], true);
    // 15W: 12.5 + 1.5 = 14 W nominal, 19.54 x 0.9 / 14 x 60 = 75.4 min; but 12.5 + 3.5 + 2 = 18 W
    // worst, 18.56 x 0.85 / 18 x 60 = 52.6 min: the 7 % margin of the nominal case is gone.
    near(&mode(&v, "15W")["nominal"]["runtime_min"], 75.4, 0.1);
    near(&mode(&v, "15W")["worst"]["power_w"], 18.0, 1e-9);
    near(&mode(&v, "15W")["worst"]["runtime_min"], 52.6, 0.1);
    assert_eq!(v["modes_meeting_requirement"], serde_json::json!(["7W"]));
    // 15W's worst case needs 18 W x 70/60 h / 0.85 = 24.71 Wh usable, at 11.1 V x 0.8 x 0.95
    // per labelled Ah = 8.436 Wh/Ah: 2929 mAh; 7W's 13 W: 17.84 Wh, 2115 mAh.
    near(&mode(&v, "15W")["min_capacity_mah"], 2929.0, 1.0);
    near(&mode(&v, "7W")["min_capacity_mah"], 2115.0, 1.0);
}

#[test]
fn check_uses_the_worst_case_and_says_which_mode_lasts() {
    let ok = run(&["battery", "budget", "--check"]);
    assert_eq!(ok.status.code(), Some(0), "the kit's 7W: {}", stderr(&ok));
    // 15W lasts 75 min nominally, but not in the worst case.
    let bad = run(&["battery", "budget", "--check", "--mode", "15W"]);
    assert_eq!(bad.status.code(), Some(1));
    let e = stderr(&bad);
    assert!(e.contains("in the worst case") && e.contains("7W does") && e.contains("2929 mAh"), "{e}");
    // The mutation of the kit itself: configured in 15W, the default check fails.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("kit.toml");
    let kit = pepper_kit::kit::DEFAULT_KIT_TOML.replace("configured_mode = \"7W\"", "configured_mode = \"15W\"");
    std::fs::write(&path, kit).unwrap();
    let bad = run(&["battery", "budget", "--check", "--kit", path.to_str().unwrap()]);
    assert_eq!(bad.status.code(), Some(1), "{}", stderr(&bad));
    let unknown = run(&["battery", "budget", "--mode", "99W"]);
    assert_eq!(unknown.status.code(), Some(2));
}

#[test]
fn a_bigger_pack_or_a_better_converter_changes_the_verdict() {
    let dir = tempfile::tempdir().unwrap();
    let kit = pepper_kit::kit::DEFAULT_KIT_TOML
        .replace("capacity_mah = 2200.0", "capacity_mah = 3000.0")
        .replace("efficiency_worst = 0.85", "efficiency_worst = 0.88");
    let path = dir.path().join("kit.toml");
    std::fs::write(&path, kit).unwrap();
    let v = budget(&["--kit", path.to_str().unwrap(), "--mode", "15W"]);
    // 15W with a 3 Ah pack: 3 x 11.1 x 0.8 x 0.95 = 25.31 Wh; x 0.88 / 18 W x 60 = 74.2 min.
    near(&v["worst_runtime_min"], 74.2, 0.1);
    assert_eq!(v["meets_requirement"], true);
}

/// `battery measure` with `args`: its JSON record and the exit code.
fn measure(args: &[String]) -> (serde_json::Value, i32, String) {
    let mut all: Vec<String> = ["--json", "battery", "measure"].map(String::from).to_vec();
    all.extend(args.iter().cloned());
    let refs: Vec<&str> = all.iter().map(String::as_str).collect();
    let o = run(&refs);
    let v = json_lines(&o).into_iter().find(|l| l["event"] == "battery_measure").unwrap_or_default();
    (v, code(&o), stderr(&o))
}

fn log_of(t: &tempfile::TempDir, name: &str) -> String {
    t.path().join(name).to_str().unwrap().to_string()
}

fn tegrastats_log(dir: &std::path::Path, name: &str, lines: &[String]) -> String {
    let p = dir.join(name);
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    p.to_str().unwrap().to_string()
}

#[test]
fn a_tegrastats_log_gives_mean_p95_max_and_the_runtime_by_hand() {
    let t = tempfile::tempdir().unwrap();
    // JetPack 6 lines (hardware-facts.md's format), one a second.
    let mw = [4000, 5000, 5000, 6000, 6000, 6000, 7000, 7000, 8000, 12000];
    let lines: Vec<String> = mw
        .iter()
        .enumerate()
        .map(|(i, w)| format!("11-30-2025 13:26:{i:02} RAM 2461/7620MB CPU [19%@729] GR3D_FREQ 0%@[305] VDD_IN {w}mW/{w}mW VDD_SOC 1624mW/1624mW"))
        .collect();
    let log = tegrastats_log(t.path(), "jp6.log", &lines);
    let (v, code, err) = measure(&["--tegrastats".into(), log.clone()]);
    assert_eq!(code, 0, "{err}");
    let s = &v["stats"];
    assert_eq!((s["samples"].as_u64(), s["seconds"].as_f64()), (Some(10), Some(9.0)));
    // Mean 66 / 10 = 6.6 W; nearest-rank p95 of 10 is the 10th: 12 W; max 12 W; min 4 W.
    near(&s["mean_w"], 6.6, 1e-9);
    near(&s["p95_w"], 12.0, 1e-9);
    near(&s["max_w"], 12.0, 1e-9);
    near(&s["min_w"], 4.0, 1e-9);
    assert!(s["min_v"].is_null(), "tegrastats gives no voltage");
    let p = &v["prediction"];
    // Nominal: 6.6 + 1.5 (camera typical) + 2.0 (board extras) = 10.1 W; 19.536 Wh x 0.9 / 10.1 x 60.
    near(&p["nominal_load_w"], 10.1, 1e-9);
    near(&p["nominal_runtime_min"], 19.536 * 0.9 / 10.1 * 60.0, 1e-6);
    // Worst: 12 + 3.5 (camera peak) + 2.0 = 17.5 W; 2.2 x 0.95 x 11.1 x 0.8 = 18.5592 Wh x 0.85.
    near(&p["worst_load_w"], 17.5, 1e-9);
    near(&p["worst_runtime_min"], 18.5592 * 0.85 / 17.5 * 60.0, 1e-6);
    assert_eq!(p["passes"], false, "54 min < 70 + 5");
    assert!(p["added"].as_array().unwrap().iter().all(|a| a["from_kit"] == true));
    let (_, code, err) = measure(&["--tegrastats".into(), log, "--check".into()]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("less than the required 70 min + 5 min margin"), "{err}");

    // An older Jetson's POM_5V_IN, no stamps, tegrastats --interval 500: timed by the interval.
    let old: Vec<String> =
        [2000, 3000, 4000, 5000].iter().map(|w| format!("RAM 1/2MB GR3D_FREQ 0%@76 POM_5V_IN {w}/{w}")).collect();
    let (v, code, err) = measure(&[
        "--tegrastats".into(),
        tegrastats_log(t.path(), "old.log", &old),
        "--interval-ms".into(),
        "500".into(),
    ]);
    assert_eq!(code, 0, "{err}");
    near(&v["stats"]["mean_w"], 3.5, 1e-9);
    near(&v["stats"]["seconds"], 1.5, 1e-9);
    // A light load passes: worst 4 + 3.5 + 2 = 9.5 W, 18.5592 x 0.85 / 9.5 x 60 = 99.6 min.
    let light: Vec<String> =
        (0..10).map(|i| format!("11-30-2025 13:26:{i:02} RAM 1/2MB VDD_IN 4000mW/4000mW")).collect();
    let (v, code, err) =
        measure(&["--tegrastats".into(), tegrastats_log(t.path(), "light.log", &light), "--check".into()]);
    assert_eq!(code, 0, "{err}");
    near(&v["prediction"]["worst_runtime_min"], 18.5592 * 0.85 / 9.5 * 60.0, 1e-6);
    // The plot: an SVG with the trace, both discharge lines and the requirement, by their labels.
    let svg = t.path().join("trace.svg");
    let (_, code, err) =
        measure(&["--tegrastats".into(), log_of(&t, "jp6.log"), "--plot".into(), svg.to_str().unwrap().into()]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg") && text.trim_end().ends_with("</svg>"), "{}", &text[..text.len().min(200)]);
    for label in [
        "VDD_IN power (measured)",
        "mean 6.60 W",
        "p95 12.00 W",
        "nominal: 104 min",
        "worst case: 54 min",
        "required 70 min",
    ] {
        assert!(text.contains(label), "{label} is not in the plot");
    }
    // The same plot as a picture: the trace, the mean and the p95 in their colours, and the
    // captions set in the font (dark pixels in the title's band, which is blank without text).
    let png = t.path().join("trace.png");
    let (_, code, err) =
        measure(&["--tegrastats".into(), log_of(&t, "jp6.log"), "--plot".into(), png.to_str().unwrap().into()]);
    assert_eq!(code, 0, "{err}");
    let img = image::open(&png).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (900, 640));
    for colour in [[0u8, 0, 255], [0, 255, 0], [255, 0, 0]] {
        assert!(img.pixels().filter(|p| p.0 == colour).count() > 200, "no {colour:?} line");
    }
    let title_ink =
        (0..900).flat_map(|x| (0..30).map(move |y| (x, y))).filter(|&(x, y)| img.get_pixel(x, y).0[0] < 128).count();
    assert!(title_ink > 100, "the caption is not drawn: {title_ink} dark pixels");
    let (_, code, err) = measure(&[
        "--tegrastats".into(),
        log_of(&t, "jp6.log"),
        "--plot".into(),
        t.path().join("x.gif").to_str().unwrap().into(),
    ]);
    assert!(code == 2 && err.contains("SVG or PNG"), "{err}");
    // A log without power fields: refused, named.
    let (_, code, err) = measure(&["--tegrastats".into(), tegrastats_log(t.path(), "none.log", &["RAM 1/2MB".into()])]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("no power samples in tegrastats log") && err.contains("none.log"), "{err}");
}

#[test]
fn the_jetsons_ina3221_is_sampled_in_one_command_and_its_alerts_and_sag_are_reported() {
    use super::sshd::{INA3221_DIR, Sshd, set_vdd_in};
    let s = Sshd::jetson();
    let flags = s.flags(&s.trusted_known_hosts());
    // A steady 19.008 V x 420 mA = 7.98336 W, 2 s at 10 Hz: 20 samples.
    let mut args: Vec<String> = ["--seconds", "2", "--rate-hz", "10"].map(String::from).to_vec();
    args.extend(flags.iter().cloned());
    let (v, code, err) = measure(&args);
    assert_eq!(code, 0, "{err}");
    let st = &v["stats"];
    assert_eq!(st["samples"], 20, "{v}");
    near(&st["mean_w"], 7.98336, 1e-9);
    near(&st["min_v"], 19.008, 1e-9);
    assert_eq!((st["crit_alarms"].as_u64(), st["warn_alarms"].as_u64()), (Some(0), Some(0)));
    assert!(v["prediction"]["under_voltage"].is_null());
    assert!(v["source"].as_str().unwrap().ends_with("hwmon3 channel 1"), "found by its label: {v}");

    // A load step in the middle: 19.008 V x 263 mA, then the rail sags to 16 V at 625 mA (10 W)
    // with the critical current alert up, as with a thin cable.
    set_vdd_in(s.dir.path(), 19008, 263, false, false);
    let dir = s.dir.path().to_path_buf();
    let step = std::thread::spawn(move || {
        std::thread::sleep(std::time::Duration::from_millis(1500));
        set_vdd_in(&dir, 16000, 625, true, false);
    });
    let mut args: Vec<String> = ["--seconds", "3", "--rate-hz", "10"].map(String::from).to_vec();
    args.extend(flags.iter().cloned());
    let (v, code, err) = measure(&args);
    step.join().unwrap();
    assert_eq!(code, 0, "{err}");
    let st = &v["stats"];
    near(&st["min_w"], 19.008 * 0.263, 1e-9);
    near(&st["max_w"], 10.0, 1e-9);
    near(&st["min_v"], 16.0, 1e-9);
    let mean = st["mean_w"].as_f64().unwrap();
    assert!(mean > 19.008 * 0.263 && mean < 10.0, "{mean}");
    assert!(st["crit_alarms"].as_u64().unwrap() > 0, "{st}");
    let uv = v["prediction"]["under_voltage"].as_str().unwrap();
    assert!(uv.contains("VDD_IN fell to 16.00 V with the converter set to 19.0 V"), "{uv}");

    // No INA3221: a clear error that names the rail and the way out.
    std::fs::remove_dir_all(s.path(INA3221_DIR)).unwrap();
    let mut args: Vec<String> = ["--seconds", "1"].map(String::from).to_vec();
    args.extend(flags.iter().cloned());
    let (_, code, err) = measure(&args);
    assert_ne!(code, 0);
    assert!(err.contains("no INA3221 channel labelled VDD_IN") && err.contains("--tegrastats"), "{err}");
}

/// Throttling is logged with the power: the module's over-current event counters (NVIDIA's
/// `soctherm_oc` hwmon) read with every sample. Events while VDD_IN sags are put on the supply
/// or its cable; a throttled measurement fails `--check`, since the module drew less than the
/// load asked for. A kernel without the counters says so.
#[test]
fn throttling_events_are_logged_with_the_power_and_fail_the_check() {
    use super::sshd::{OC_EVENTS_DIR, Sshd, set_oc_events, set_vdd_in};
    let s = Sshd::jetson();
    let mut args: Vec<String> = ["--seconds", "3", "--rate-hz", "10", "--check"].map(String::from).to_vec();
    args.extend(s.flags(&s.trusted_known_hosts()));

    // Counters present and still: nothing throttled, and a light 5 W load passes.
    set_oc_events(s.dir.path(), [4, 0, 17]);
    set_vdd_in(s.dir.path(), 19008, 263, false, false);
    let (v, status, err) = measure(&args);
    assert_eq!(status, 0, "{err}");
    assert_eq!(v["stats"]["oc_events"], serde_json::json!([0, 0, 0]), "{v}");
    assert!(v["prediction"]["throttled"].is_null() && v["throttles"] == serde_json::json!([]), "{v}");

    // 1.5 s in, the rail sags to 16 V at 625 mA and OC1 counts two events, then one more.
    let dir = s.dir.path().to_path_buf();
    let step = std::thread::spawn(move || {
        std::thread::sleep(std::time::Duration::from_millis(1500));
        set_vdd_in(&dir, 16000, 625, true, false);
        // After the sag has been sampled: the events come with the low voltage, not before it.
        std::thread::sleep(std::time::Duration::from_millis(300));
        set_oc_events(&dir, [6, 0, 17]);
        std::thread::sleep(std::time::Duration::from_millis(500));
        set_oc_events(&dir, [7, 0, 17]);
    });
    let o = {
        let mut all: Vec<String> = ["battery", "measure"].map(String::from).to_vec();
        all.extend(args.iter().cloned());
        let refs: Vec<&str> = all.iter().map(String::as_str).collect();
        run(&[&["--json"], refs.as_slice()].concat())
    };
    step.join().unwrap();
    assert_eq!(code(&o), 1, "{}", stderr(&o));
    let v = json_lines(&o).into_iter().find(|l| l["event"] == "battery_measure").unwrap();
    assert_eq!(v["stats"]["oc_events"], serde_json::json!([3, 0, 0]), "{v}");
    let th = v["throttles"].as_array().unwrap();
    assert_eq!(th.iter().map(|t| t["events"].as_u64().unwrap()).sum::<u64>(), 3, "{v}");
    for t in th {
        assert_eq!(t["counter"], 1);
        near(&t["power_w"], 10.0, 1e-9);
        near(&t["volts"], 16.0, 1e-9);
    }
    let why = v["prediction"]["throttled"].as_str().unwrap();
    assert!(why.contains("OC1 3") && why.contains("VDD_IN was down to 16.00 V") && why.contains("cable"), "{why}");
    assert!(stderr(&o).contains("does not count"), "{}", stderr(&o));

    // Throttled with VDD_IN holding: the load, not the supply.
    set_vdd_in(s.dir.path(), 19008, 700, true, false);
    let dir = s.dir.path().to_path_buf();
    let step = std::thread::spawn(move || {
        std::thread::sleep(std::time::Duration::from_millis(1500));
        set_oc_events(&dir, [8, 0, 17]);
    });
    let (v, status, _) = measure(&args);
    step.join().unwrap();
    assert_eq!(status, 1);
    let why = v["prediction"]["throttled"].as_str().unwrap();
    assert!(why.contains("VDD_IN held up") && why.contains("lower mode"), "{why}");

    // No counters on this kernel: not counted, and said.
    std::fs::remove_dir_all(s.path(OC_EVENTS_DIR)).unwrap();
    let plain: Vec<String> = args.iter().filter(|a| *a != "--check").cloned().collect();
    let text = {
        let mut all: Vec<String> = ["battery", "measure"].map(String::from).to_vec();
        all.extend(plain.iter().cloned());
        let refs: Vec<&str> = all.iter().map(String::as_str).collect();
        stdout(&run(&refs))
    };
    assert!(text.contains("throttling: not counted (no `soctherm_oc` hwmon"), "{text}");
}

/// `--under-load`: the runtime's status file read before and after the sampling (the rate
/// counted from its frames, 29.6 a second as the simulated runtime writes them); a stopped
/// service, no status file or one that stops being written are refused with the fix.
#[test]
fn under_load_needs_the_runtime_processing_and_reports_its_rate() {
    use super::doctor::{LiveStatus, PROCESSED_HZ, now, write_status};
    use super::sshd::Sshd;
    let s = Sshd::jetson();
    let mut args: Vec<String> = ["--seconds", "2", "--rate-hz", "10", "--under-load"].map(String::from).to_vec();
    args.extend(s.flags(&s.trusted_known_hosts()));

    // The service is not running.
    let (_, code, err) = measure(&args);
    assert_eq!(code, 3, "{err}");
    assert!(
        err.contains("pepper-kit.service is inactive") && err.contains("sudo systemctl start pepper-kit.service"),
        "{err}"
    );

    // Running, but no status file: the runtime's unit installed (as provision does) and active.
    std::fs::copy(
        super::common::root().join("provisioning/systemd/pepper-kit.service"),
        s.path("etc/systemd/system/pepper-kit.service"),
    )
    .unwrap();
    s.mark_service_active("pepper-kit.service", true);
    let (_, code, err) = measure(&args);
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("/run/pepper-kit/status.json is missing"), "{err}");

    // Processing: the load is recorded next to the power.
    let live = LiveStatus::start(&s.status_file());
    std::thread::sleep(std::time::Duration::from_millis(700));
    let (v, code, err) = measure(&args);
    assert_eq!(code, 0, "{err}");
    let load = &v["load"];
    assert_eq!(load["provider"], "TensorRT", "{v}");
    let hz = load["counted_hz"].as_f64().unwrap();
    // Frames rounded at each write: within a frame over the >= 2 s between the readings.
    assert!((hz - PROCESSED_HZ).abs() < 1.0, "{load}");
    assert!(load["seconds"].as_f64().unwrap() >= 1.5, "{load}");
    near(&v["stats"]["mean_w"], 7.98336, 1e-9);
    drop(live);

    // The runtime stops writing: a stale file is refused before sampling.
    write_status(&s.status_file(), now() - 400.0, now() - 30.0);
    let (_, code, err) = measure(&args);
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("was last written 3") && err.contains("the runtime is not running"), "{err}");

    // Without --under-load nothing of the runtime is asked for, and no load is reported.
    let plain: Vec<String> = args.iter().filter(|a| *a != "--under-load").cloned().collect();
    let (v, code, err) = measure(&plain);
    assert_eq!(code, 0, "{err}");
    assert!(v["load"].is_null(), "{v}");
}
