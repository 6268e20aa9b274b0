//! Image sequences through the pipelined path (decoding a frame or two ahead on a second
//! thread): results come out in the order given, each with its own image's people, and a bad
//! file in the middle is reported at its place, naming it, with the usual exit code. And the
//! default rectangular input (dynamic model, 640x384 for 1280x720) finds the same people as the
//! square 640x640 input of the static model on both sample photos.

use serde_json::Value;

use crate::common::{code, data, json_lines, model, root, run, run_in, stderr};
use crate::synthetic::recording::camera_info_yaml;

fn f(v: &Value) -> f32 {
    v.as_f64().expect("a number") as f32
}

#[test]
fn detect_keeps_the_order_and_names_a_bad_file_in_the_middle() {
    let dir = tempfile::tempdir().unwrap();
    // bus (810x1080, 4 people) and zidane (1280x720, 2 people) in an irregular order, one broken.
    let order = ["bus", "zidane", "zidane", "bus", "broken", "zidane", "bus", "bus", "zidane"];
    let mut paths = Vec::new();
    for (i, kind) in order.iter().enumerate() {
        let path = dir.path().join(format!("{i:02}-{kind}.jpg"));
        match *kind {
            "broken" => std::fs::write(&path, b"\xff\xd8\xff\xe0 not a whole JPEG").unwrap(),
            photo => {
                std::fs::copy(data(&format!("images/{photo}.jpg")), &path).unwrap();
            }
        }
        paths.push(path.to_str().unwrap().to_string());
    }
    let mut args = vec!["detect", "--json"];
    args.extend(paths.iter().map(String::as_str));
    let out = run(&args);
    assert_eq!(code(&out), 2, "{}", stderr(&out));
    assert!(stderr(&out).contains("04-broken.jpg"), "{}", stderr(&out));
    assert!(!stderr(&out).contains("panicked"), "{}", stderr(&out));
    let lines = json_lines(&out);
    // One line per image in the order given (the broken one as an error line), then the summary.
    assert_eq!(lines.len(), order.len() + 1, "{lines:?}");
    let summary = lines.last().unwrap();
    assert!(summary["error"].as_str().unwrap().contains("1 of 9 images could not be processed"), "{summary}");
    for ((line, kind), path) in lines.iter().zip(order).zip(&paths) {
        if kind == "broken" {
            assert_eq!(line["exit_code"], 2, "{line}");
            assert!(line["error"].as_str().unwrap().contains("04-broken.jpg"), "{line}");
            continue;
        }
        assert_eq!(line["image"].as_str().unwrap(), path);
        let (w, people) = if kind == "bus" { (810, 4) } else { (1280, 2) };
        assert_eq!(line["width"], w, "{path}");
        assert_eq!(line["people"].as_array().unwrap().len(), people, "{path}");
    }
}

#[test]
fn perceive_keeps_the_order_and_stops_at_a_bad_colour_frame() {
    let dir = tempfile::tempdir().unwrap();
    for sub in ["color", "depth"] {
        std::fs::create_dir_all(dir.path().join(sub)).unwrap();
    }
    let intr = crate::synthetic::d435_intrinsics(1.0);
    std::fs::write(dir.path().join("camera_info.yaml"), camera_info_yaml(&intr)).unwrap();
    for i in 0..7 {
        let color = dir.path().join(format!("color/{i:06}.jpg"));
        if i == 4 {
            std::fs::write(&color, b"\xff\xd8\xff\xe0 not a whole JPEG").unwrap();
        } else {
            std::fs::copy(data("images/zidane.jpg"), &color).unwrap();
        }
        image::ImageBuffer::<image::Luma<u16>, _>::from_pixel(1280, 720, image::Luma([2500u16]))
            .save(dir.path().join(format!("depth/{i:06}.png")))
            .unwrap();
    }
    let out = run(&["perceive", "--json", "--frames", dir.path().to_str().unwrap()]);
    assert_eq!(code(&out), 2, "{}", stderr(&out));
    assert!(stderr(&out).contains("000004.jpg"), "{}", stderr(&out));
    let lines = json_lines(&out);
    // Frames 0-3 in order, then the error as the last line.
    let frames: Vec<&str> = lines.iter().filter_map(|l| l["frame"].as_str()).collect();
    assert_eq!(frames, ["000000", "000001", "000002", "000003"]);
    assert!(lines.last().unwrap()["error"].as_str().unwrap().contains("000004.jpg"), "{lines:?}");
    assert_eq!(lines[3]["people"].as_array().unwrap().len(), 2);
}

/// `detect --json` of the two sample photos with `extra` arguments, run in `dir`.
fn people_of_both_photos(dir: &std::path::Path, extra: &[&str]) -> Vec<Vec<Value>> {
    let (bus, zidane) = (data("images/bus.jpg"), data("images/zidane.jpg"));
    let mut args = vec!["detect", "--json"];
    args.extend_from_slice(extra);
    args.extend([bus.to_str().unwrap(), zidane.to_str().unwrap()]);
    let out = run_in(dir, &args);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    json_lines(&out).iter().map(|l| l["people"].as_array().unwrap().clone()).collect()
}

fn iou(a: &Value, b: &Value) -> f32 {
    let (a, b): (Vec<f32>, Vec<f32>) = ((0..4).map(|i| f(&a[i])).collect(), (0..4).map(|i| f(&b[i])).collect());
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let area = |v: &[f32]| (v[2] - v[0]) * (v[3] - v[1]);
    w * h / (area(&a) + area(&b) - w * h)
}

#[test]
fn the_default_rect_input_agrees_with_the_square_input_on_both_photos() {
    // The default: the dynamic model, fed 480x640 (bus) and 640x384 (zidane).
    let rect = people_of_both_photos(&root(), &[]);
    let square = people_of_both_photos(&root(), &["--model", model().to_str().unwrap()]);
    for (photo, (r, s)) in ["bus.jpg", "zidane.jpg"].iter().zip(rect.iter().zip(&square)) {
        assert_eq!(r.len(), s.len(), "{photo}: people, rect against square");
        for p in r {
            // Its match: the square person with the largest box overlap.
            let q =
                s.iter().max_by(|a, b| iou(&p["bbox"], &a["bbox"]).total_cmp(&iou(&p["bbox"], &b["bbox"]))).unwrap();
            let overlap = iou(&p["bbox"], &q["bbox"]);
            assert!((f(&p["score"]) - f(&q["score"])).abs() < 0.1, "{photo}: scores {} {}", p["score"], q["score"]);
            if f(&p["score"]).min(f(&q["score"])) < 0.5 {
                // The man cut off at bus.jpg's left edge (0.45): the model is unsure how far he
                // goes down, in Ultralytics' own predict as well (IoU 0.62 between the two inputs).
                assert!(overlap > 0.5, "{photo}: box IoU {overlap} of an unsure person");
                continue;
            }
            assert!(overlap > 0.9, "{photo}: box IoU {overlap}");
            // Keypoints both score >= 0.5, against the person's height (bus.jpg's are 460-510 px).
            let height = f(&p["bbox"][3]) - f(&p["bbox"][1]);
            let mut distances = Vec::new();
            for k in 0..17 {
                let (a, b) = (&p["keypoints"][k], &q["keypoints"][k]);
                // Outside the image (null) in either: not placed, nothing to compare.
                if !a.is_null() && !b.is_null() && f(&a[2]) >= 0.5 && f(&b[2]) >= 0.5 {
                    let d = ((f(&a[0]) - f(&b[0])).powi(2) + (f(&a[1]) - f(&b[1])).powi(2)).sqrt();
                    assert!(d < 0.08 * height, "{photo}: keypoint {k} {d:.1} px apart, person {height:.0} px tall");
                    distances.push(d);
                }
            }
            assert!(distances.len() >= 5, "{photo}: {} confident keypoints in both", distances.len());
            let mean = distances.iter().sum::<f32>() / distances.len() as f32;
            assert!(
                mean < 0.025 * height,
                "{photo}: keypoints {mean:.1} px apart on average, person {height:.0} px tall"
            );
        }
    }
    // `detect.rect = false` feeds the dynamic model the whole 640x640: the static model's numbers.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("pepper-kit.toml"), "[detect]\nrect = false\n").unwrap();
    let dynamic_square = people_of_both_photos(
        dir.path(),
        &["--model", root().join("models/yolo11n-pose-dynamic.onnx").to_str().unwrap()],
    );
    for (a, b) in dynamic_square.iter().flatten().zip(square.iter().flatten()) {
        assert!(iou(&a["bbox"], &b["bbox"]) > 0.999 && (f(&a["score"]) - f(&b["score"])).abs() < 1e-3);
    }
    assert_eq!(dynamic_square.iter().map(Vec::len).sum::<usize>(), square.iter().map(Vec::len).sum::<usize>());
}
