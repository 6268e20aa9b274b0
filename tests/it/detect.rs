//! `pepper-kit detect` with the real ONNX Runtime and the shipped YOLO11n-pose model, held to
//! the reference: tests/data/reference/yolo11n-pose.json, made by tests/reference/pose_reference.py
//! (Ultralytics' pipeline step by step with OpenCV and ONNX Runtime). And every bad input.

use serde_json::Value;

use crate::common::{code, data, json_lines, model, root, run, stderr, stdout};

fn reference() -> Value {
    let text = std::fs::read_to_string(data("reference/yolo11n-pose.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().expect("a number")
}

/// Largest differences (box px, keypoint px, score) between our result and the reference for one image.
fn compare(ours: &Value, theirs: &Value) -> (f64, f64, f64) {
    let (a, b) = (ours["people"].as_array().unwrap(), theirs["people"].as_array().unwrap());
    assert_eq!(a.len(), b.len(), "number of people in {}", theirs["image"]);
    let (mut dbox, mut dkp, mut dscore) = (0f64, 0f64, 0f64);
    for (p, q) in a.iter().zip(b) {
        for i in 0..4 {
            dbox = dbox.max((f(&p["bbox"][i]) - f(&q["bbox"][i])).abs());
        }
        dscore = dscore.max((f(&p["score"]) - f(&q["score"])).abs());
        let (w, h) = (f(&theirs["width"]), f(&theirs["height"]));
        for k in 0..17 {
            let (pk, qk) = (&p["keypoints"][k], &q["keypoints"][k]);
            if pk.is_null() || qk.is_null() {
                // Outside the image: missing for us, clamped to the border by Ultralytics; the
                // other side of the comparison has it at (or within 2 px of) the border.
                let seen = if pk.is_null() { qk } else { pk };
                if !seen.is_null() {
                    let (x, y) = (f(&seen[0]), f(&seen[1]));
                    let on_border = x <= 2.0 || y <= 2.0 || x >= w - 2.0 || y >= h - 2.0;
                    assert!(on_border, "keypoint {k} is null on one side, inside at ({x}, {y}) on the other");
                }
                continue;
            }
            dscore = dscore.max((f(&pk[2]) - f(&qk[2])).abs());
            // Where the model is unsure the point wanders; hold the confident ones to the pixel.
            if f(&qk[2]) >= 0.5 {
                dkp = dkp.max((f(&pk[0]) - f(&qk[0])).abs()).max((f(&pk[1]) - f(&qk[1])).abs());
            }
        }
    }
    (dbox, dkp, dscore)
}

fn detect_json(model_path: &std::path::Path) -> Vec<Value> {
    detect_json_with(model_path, &[])
}

fn detect_json_with(model_path: &std::path::Path, extra: &[&str]) -> Vec<Value> {
    let (bus, zidane) = (data("images/bus.jpg"), data("images/zidane.jpg"));
    let mut args = vec!["detect", "--json", "--model", model_path.to_str().unwrap()];
    args.extend_from_slice(extra);
    args.extend([bus.to_str().unwrap(), zidane.to_str().unwrap()]);
    let out = run(&args);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    json_lines(&out)
}

#[test]
fn agrees_with_the_ultralytics_reference_on_both_photos() {
    let lines = detect_json(&model());
    let reference = reference();
    assert_eq!(lines.len(), 2);
    for (ours, theirs) in lines.iter().zip(reference["results"].as_array().unwrap()) {
        assert!(ours["image"].as_str().unwrap().ends_with(theirs["image"].as_str().unwrap()));
        assert_eq!(ours["width"], theirs["width"]);
        assert_eq!(ours["height"], theirs["height"]);
        let (dbox, dkp, dscore) = compare(ours, theirs);
        println!("{}: max box diff {dbox:.2} px, keypoint diff {dkp:.2} px, score diff {dscore:.4}", theirs["image"]);
        assert!(dbox <= 2.0, "box differs by {dbox} px");
        assert!(dkp <= 2.0, "keypoint differs by {dkp} px");
        assert!(dscore <= 0.02, "score differs by {dscore}");
    }
    // bus.jpg: four people, best first; the one cut off at the left edge is the least sure.
    let bus = lines[0]["people"].as_array().unwrap();
    assert_eq!(bus.len(), 4);
    assert!(bus.windows(2).all(|w| f(&w[0]["score"]) >= f(&w[1]["score"])));
    assert!(f(&bus[3]["bbox"][0]) < 5.0 && f(&bus[3]["score"]) < 0.6);
    // Every keypoint lies inside the image, or is null.
    for (line, (w, h)) in lines.iter().zip([(810.0, 1080.0), (1280.0, 720.0)]) {
        for p in line["people"].as_array().unwrap() {
            for k in p["keypoints"].as_array().unwrap().iter().filter(|k| !k.is_null()) {
                assert!((0.0..w).contains(&f(&k[0])) && (0.0..h).contains(&f(&k[1])), "{k}");
            }
        }
    }
    // zidane.jpg: both men's hips and legs are below the frame, so missing, not on the last row.
    for p in lines[1]["people"].as_array().unwrap() {
        let kps = p["keypoints"].as_array().unwrap();
        assert!(kps[15].is_null() && kps[16].is_null(), "ankles: {} {}", kps[15], kps[16]);
        assert!(kps[0].is_array(), "the nose is seen");
    }
}

#[test]
fn the_dynamic_export_gives_the_same_people() {
    // Fed the whole 640x640 (`detect.rect = false`; by default it gets rectangles, see sequence.rs).
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("square.toml");
    std::fs::write(&cfg, "[detect]\nrect = false\n").unwrap();
    let stat = detect_json(&model());
    let dynamic =
        detect_json_with(&root().join("models/yolo11n-pose-dynamic.onnx"), &["--config", cfg.to_str().unwrap()]);
    assert_eq!(stat.len(), dynamic.len());
    for (a, b) in stat.iter().zip(&dynamic) {
        let (dbox, dkp, dscore) = compare(a, b);
        assert!(dbox < 0.05 && dkp < 0.05 && dscore < 1e-3, "{dbox} {dkp} {dscore}");
    }
}

#[test]
fn a_rectangular_input_on_the_dynamic_model_still_finds_everyone() {
    let zidane = data("images/zidane.jpg");
    let m = root().join("models/yolo11n-pose-dynamic.onnx");
    let out =
        run(&["detect", "--json", "--imgsz", "640x384", "--model", m.to_str().unwrap(), zidane.to_str().unwrap()]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    let people = json_lines(&out)[0]["people"].as_array().unwrap().len();
    assert_eq!(people, 2);
    let bad = run(&["detect", "--imgsz", "500x500", "--model", m.to_str().unwrap(), zidane.to_str().unwrap()]);
    assert_eq!(code(&bad), 2);
    assert!(stderr(&bad).contains("multiple of 32"), "{}", stderr(&bad));
}

#[test]
fn human_output_is_a_table_and_annotate_draws_skeletons() {
    let dir = tempfile::tempdir().unwrap();
    let bus = data("images/bus.jpg");
    let out = run(&["detect", "--annotate", dir.path().to_str().unwrap(), bus.to_str().unwrap()]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    assert!(stdout(&out).contains("bus.jpg (810x1080): 4 people"), "{}", stdout(&out));
    let drawn = image::open(dir.path().join("bus.jpg")).unwrap().to_rgb8();
    let original = image::open(&bus).unwrap().to_rgb8();
    assert_eq!(drawn.dimensions(), original.dimensions());
    let changed = drawn
        .pixels()
        .zip(original.pixels())
        .filter(|(a, b)| a.0.iter().zip(b.0.iter()).map(|(x, y)| (*x as i32 - *y as i32).abs()).max().unwrap() > 60);
    assert!(changed.count() > 2000, "skeletons were drawn");
}

#[test]
fn model_check_reports_the_shapes() {
    let out = run(&["model", "check", "--json", model().to_str().unwrap()]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    let v = &json_lines(&out)[0]["model"];
    assert_eq!(v["input_shape"], serde_json::json!([1, 3, 640, 640]));
    assert_eq!(v["output_shape"], serde_json::json!([1, 56, 8400]));
    assert_eq!(v["task"], "pose");
    assert_eq!(v["provider"], "cpu");
}

#[test]
fn a_wrong_or_broken_model_is_refused_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let corrupt = dir.path().join("corrupt.onnx");
    std::fs::write(&corrupt, b"this is not a protobuf").unwrap();
    let img = data("images/zidane.jpg");
    for (m, needle) in [
        (data("models/detect-like.onnx"), "detection model"),
        (data("models/end2end-like.onnx"), "NMS"),
        (corrupt.clone(), "not a valid ONNX model"),
        (dir.path().join("missing.onnx"), "missing.onnx"),
    ] {
        let out = run(&["detect", "--model", m.to_str().unwrap(), img.to_str().unwrap()]);
        assert_eq!(code(&out), 2, "{m:?}: {}", stderr(&out));
        let err = stderr(&out);
        assert!(err.contains(needle) && err.contains("hint:"), "{m:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn a_missing_onnx_runtime_says_how_to_install_it() {
    let img = data("images/zidane.jpg");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pepper-kit"))
        .args(["detect", "--json", img.to_str().unwrap()])
        .current_dir(root())
        .env("ORT_DYLIB_PATH", "/nonexistent/libonnxruntime.so")
        .output()
        .unwrap();
    assert_eq!(code(&out), 3);
    let err = stderr(&out);
    assert!(err.contains("ORT_DYLIB_PATH") && err.contains("pip install onnxruntime"), "{err}");
    // CI gets the failure as JSON on stdout too.
    let v = &json_lines(&out)[0];
    assert_eq!(v["exit_code"], 3);
    // A file that is not a library at all.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pepper-kit"))
        .args(["detect", img.to_str().unwrap()])
        .current_dir(root())
        .env("ORT_DYLIB_PATH", data("images/bus.jpg"))
        .output()
        .unwrap();
    assert_eq!(code(&out), 3, "{}", stderr(&out));
    assert!(stderr(&out).contains("cannot load"), "{}", stderr(&out));
}

#[test]
fn bad_images_are_named_and_the_others_still_processed() {
    let dir = tempfile::tempdir().unwrap();
    let broken = dir.path().join("broken.jpg");
    std::fs::write(&broken, b"\xff\xd8\xff\xe0 truncated").unwrap();
    let good = data("images/zidane.jpg");
    let out = run(&["detect", "--json", broken.to_str().unwrap(), good.to_str().unwrap()]);
    assert_eq!(code(&out), 2);
    assert!(stderr(&out).contains("broken.jpg"), "{}", stderr(&out));
    let lines = json_lines(&out);
    assert!(lines.iter().any(|l| l["people"].as_array().is_some_and(|p| p.len() == 2)), "zidane.jpg still processed");
    let missing = run(&["detect", "nothing-here.jpg"]);
    assert_eq!(code(&missing), 2);
    assert!(stderr(&missing).contains("nothing-here.jpg"));
}

#[test]
fn truncated_images_are_errors_not_empty_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let full = std::fs::read(data("images/zidane.jpg")).unwrap();
    let jpeg = dir.path().join("zidane-cut.jpg");
    std::fs::write(&jpeg, &full[..full.len() * 6 / 10]).unwrap();
    let mut png_bytes = std::io::Cursor::new(Vec::new());
    image::open(data("images/zidane.jpg")).unwrap().write_to(&mut png_bytes, image::ImageFormat::Png).unwrap();
    let png_bytes = png_bytes.into_inner();
    let png = dir.path().join("zidane-cut.png");
    std::fs::write(&png, &png_bytes[..png_bytes.len() * 6 / 10]).unwrap();
    for (path, kind) in [(&jpeg, "JPEG"), (&png, "PNG")] {
        let out = run(&["detect", "--json", path.to_str().unwrap()]);
        assert_eq!(code(&out), 2, "{}", stdout(&out));
        let err = stderr(&out);
        let name = path.file_name().unwrap().to_str().unwrap();
        assert!(err.contains(name) && err.contains(&format!("truncated or corrupt {kind}")), "{err}");
        assert!(err.contains("re-record or remove it") && !err.contains("panicked"), "{err}");
        // CI gets one error object, no "0 people" record.
        let lines = json_lines(&out);
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert_eq!(lines[0]["exit_code"], 2);
        assert!(lines[0]["error"].as_str().unwrap().contains(&format!("{name}: truncated or corrupt {kind}")));
        assert!(lines[0]["hint"].as_str().unwrap().contains("re-record or remove it"));
    }
    // Among good images: named as a failure, the good one still processed.
    let out = run(&["detect", "--json", jpeg.to_str().unwrap(), data("images/zidane.jpg").to_str().unwrap()]);
    assert_eq!(code(&out), 2);
    let lines = json_lines(&out);
    assert!(lines[0]["error"].as_str().unwrap().contains("truncated or corrupt JPEG"), "{lines:?}");
    assert_eq!(lines[1]["people"].as_array().unwrap().len(), 2);
}

#[test]
fn usage_errors_exit_2() {
    assert_eq!(code(&run(&["detect"])), 2);
    assert_eq!(code(&run(&["detect", "--no-such-flag", "x.jpg"])), 2);
    assert_eq!(code(&run(&["detect", "--conf", "1.5", "x.jpg"])), 2);
    assert_eq!(code(&run(&["--help"])), 0);
}

#[test]
fn an_unavailable_provider_falls_back_to_the_cpu_with_a_warning() {
    // The CPU build of ONNX Runtime has neither TensorRT nor CUDA.
    let out = run(&["model", "check", "--json", "--provider", "tensorrt"]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    assert_eq!(json_lines(&out)[0]["model"]["provider"], "cpu");
    let err = stderr(&out);
    assert!(err.contains("TensorRT") && err.contains("falling back"), "{err}");
}

#[test]
fn a_settings_file_changes_the_threshold_and_bad_keys_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("pepper-kit.toml");
    std::fs::write(&cfg, "[detect]\nconf = 0.6\n").unwrap();
    let bus = data("images/bus.jpg");
    let out = run(&["detect", "--json", "--config", cfg.to_str().unwrap(), bus.to_str().unwrap()]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    // The person cut off at the edge (score 0.45) is gone.
    assert_eq!(json_lines(&out)[0]["people"].as_array().unwrap().len(), 3);
    let shown = run(&["config", "show", "--json", "--config", cfg.to_str().unwrap()]);
    assert_eq!(json_lines(&shown)[0]["detect"]["conf"], 0.6);
    std::fs::write(&cfg, "[detect]\nconfidence = 0.6\n").unwrap();
    let out = run(&["detect", "--config", cfg.to_str().unwrap(), bus.to_str().unwrap()]);
    assert_eq!(code(&out), 2);
    assert!(stderr(&out).contains("confidence") && stderr(&out).contains("pepper-kit.toml"), "{}", stderr(&out));
}
