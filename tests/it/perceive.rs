//! `pepper-kit perceive` offline: replaying recorded detections on a frame folder, running the
//! network on colour frames, reporting in base_link, drawing, and every bad input.

use std::path::Path;

use serde_json::Value;

use crate::common::{code, data, json_lines, run, stderr};
use crate::synthetic::recording::{camera_info_yaml, write_recording, write_recording_with};
use crate::synthetic::scenes::SCENES;

fn scene(name: &str) -> &'static crate::synthetic::scenes::Scene {
    SCENES.iter().find(|s| s.name == name).unwrap()
}

fn perceive(dir: &Path, extra: &[&str]) -> std::process::Output {
    let frames = dir.to_str().unwrap().to_string();
    let dets = dir.join("detections.jsonl").to_str().unwrap().to_string();
    let mut args = vec!["perceive", "--json", "--frames", &frames, "--detections", &dets];
    args.extend_from_slice(extra);
    run(&args)
}

#[test]
fn replays_a_recording_into_tracked_people() {
    let dir = tempfile::tempdir().unwrap();
    // The first 0.9 s: both stand facing the robot.
    write_recording(dir.path(), scene("two people crossing"), 0.0, 27, 0.5, 3);
    let out = perceive(dir.path(), &[]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    let lines = json_lines(&out);
    assert_eq!(lines.len(), 27, "one line per frame");
    assert_eq!(lines[0]["people"].as_array().unwrap().len(), 0, "no one is reported before min_hits");
    let last = &lines[26];
    assert_eq!(last["frame"], "000026");
    assert!((last["stamp"].as_f64().unwrap() - 26.0 / 30.0).abs() < 1e-3);
    assert_eq!(last["frame_id"], "camera_link");
    let people = last["people"].as_array().unwrap();
    assert_eq!(people.len(), 2);
    let mut ids: Vec<u64> = people.iter().map(|p| p["id"].as_u64().unwrap()).collect();
    ids.sort();
    assert_eq!(ids, vec![1, 2]);
    for p in people {
        // Standing still and facing the robot in the first second: yaw near 180, in view.
        let yaw = p["torso_yaw_deg"].as_f64().unwrap();
        assert!(yaw.abs() > 160.0, "torso yaw {yaw}");
        let q = p["torso_quat"].as_array().unwrap();
        let half = yaw.to_radians() / 2.0;
        assert!(
            (q[0].as_f64().unwrap() - half.cos()).abs() < 1e-4 && (q[3].as_f64().unwrap() - half.sin()).abs() < 1e-4
        );
        assert_eq!(p["robot_in_fov"], true);
        assert_eq!(p["fov_source"], "gaze");
        // Facing along -x from 2 and 3 m ahead, 1.1 m to the side: the robot 29 and 20 degrees
        // off where they look.
        let angle = p["robot_view_angle_deg"].as_f64().expect("the view angle is in the JSON");
        let (x, y) = (p["position"][0].as_f64().unwrap(), p["position"][1].as_f64().unwrap());
        let truth = y.abs().atan2(x).to_degrees();
        assert!((angle - truth).abs() < 10.0, "robot_view_angle_deg {angle}, truth {truth:.1}");
        assert_eq!(p["turned_away"], false);
        let kp = p["keypoints_3d"].as_object().unwrap();
        assert_eq!(kp.len(), 17);
        assert!(kp["left_shoulder"].is_array());
        let x = p["position"][0].as_f64().unwrap();
        assert!((1.8..3.3).contains(&x), "position {x}");
    }
    // The nearer person (x = 2.0) is the engaged one.
    let engaged: Vec<&Value> = people.iter().filter(|p| p["engaged"] == true).collect();
    assert_eq!(engaged.len(), 1);
    assert!(engaged[0]["position"][0].as_f64().unwrap() < 2.5);
    assert_eq!(last["engaged_id"], engaged[0]["id"]);
}

#[test]
fn extrinsics_put_people_in_base_link() {
    let dir = tempfile::tempdir().unwrap();
    write_recording(dir.path(), scene("walk back and forth"), 0.0, 8, 0.5, 4);
    let ext = dir.path().join("extrinsics.yaml");
    std::fs::write(
        &ext,
        "parent: base_link\nchild: camera_link\ntranslation: [0.1, 0.0, 1.25]\nrotation_rpy_deg: [0, 0, 0]\n",
    )
    .unwrap();
    let plain = json_lines(&perceive(dir.path(), &[]));
    let out = perceive(dir.path(), &["--extrinsics", ext.to_str().unwrap()]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    let based = json_lines(&out);
    assert_eq!(based[7]["frame_id"], "base_link");
    let (a, b) = (&plain[7]["people"][0]["position"], &based[7]["people"][0]["position"]);
    for (axis, shift) in [(0, 0.1), (2, 1.25)] {
        let d = b[axis].as_f64().unwrap() - a[axis].as_f64().unwrap();
        assert!((d - shift).abs() < 1e-3, "axis {axis}: {d}");
    }
}

#[test]
fn annotate_writes_one_picture_per_frame() {
    let dir = tempfile::tempdir().unwrap();
    write_recording(dir.path(), scene("two people crossing"), 0.0, 6, 0.5, 5);
    let pics = dir.path().join("annotated");
    let out = perceive(dir.path(), &["--annotate", pics.to_str().unwrap()]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    let img = image::open(pics.join("000005.png")).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (640, 360));
    // The green torso arrow and the red gaze arrow are there.
    assert!(img.pixels().filter(|p| p.0 == [0, 220, 0]).count() > 20);
    assert!(img.pixels().filter(|p| p.0 == [230, 0, 0]).count() > 20);
}

#[test]
fn runs_the_network_on_colour_frames() {
    // zidane.jpg as the colour frame, a wall 2.5 m away as its depth.
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("color")).unwrap();
    std::fs::create_dir_all(dir.path().join("depth")).unwrap();
    let intr = crate::synthetic::d435_intrinsics(1.0);
    std::fs::write(dir.path().join("camera_info.yaml"), camera_info_yaml(&intr)).unwrap();
    for i in 0..4 {
        std::fs::copy(data("images/zidane.jpg"), dir.path().join(format!("color/{i:06}.jpg"))).unwrap();
        image::ImageBuffer::<image::Luma<u16>, _>::from_pixel(1280, 720, image::Luma([2500u16]))
            .save(dir.path().join(format!("depth/{i:06}.png")))
            .unwrap();
    }
    let out = run(&["perceive", "--json", "--frames", dir.path().to_str().unwrap()]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    let lines = json_lines(&out);
    assert_eq!(lines.len(), 4);
    let people = lines[3]["people"].as_array().unwrap();
    assert_eq!(people.len(), 2, "both men tracked");
    for p in people {
        assert!((p["position"][0].as_f64().unwrap() - 2.6).abs() < 0.2, "on the wall plane, pushed 0.1 m behind it");
    }
}

#[test]
fn bad_recordings_are_refused_clearly() {
    let dir = tempfile::tempdir().unwrap();
    write_recording(dir.path(), scene("walk in a circle"), 0.0, 3, 0.5, 6);
    let check = |out: std::process::Output, needle: &str| {
        assert_eq!(code(&out), 2, "{}", stderr(&out));
        assert!(stderr(&out).contains(needle), "wanted '{needle}' in: {}", stderr(&out));
        assert!(!stderr(&out).contains("panicked"));
    };
    // Depth of the wrong size.
    image::ImageBuffer::<image::Luma<u16>, _>::new(320, 180).save(dir.path().join("depth/000001.png")).unwrap();
    check(perceive(dir.path(), &[]), "depth is 320x180 but camera_info says 640x360");
    // Depth of the wrong type.
    image::RgbImage::new(640, 360).save(dir.path().join("depth/000001.png")).unwrap();
    check(perceive(dir.path(), &[]), "16-bit");
    std::fs::remove_file(dir.path().join("depth/000001.png")).unwrap();
    // A detection line for a frame that has no depth.
    check(perceive(dir.path(), &[]), "frame '000001' has no depth image");
    // A malformed camera_info.
    std::fs::write(dir.path().join("camera_info.yaml"), "image_width: [oops\n").unwrap();
    check(perceive(dir.path(), &[]), "camera_info.yaml");
    std::fs::remove_file(dir.path().join("camera_info.yaml")).unwrap();
    check(perceive(dir.path(), &[]), "camera_info.yaml");
    // No colour frames and no detections: nothing to run the network on.
    let empty = tempfile::tempdir().unwrap();
    write_recording(empty.path(), scene("walk in a circle"), 0.0, 1, 0.5, 6);
    let out = run(&["perceive", "--frames", empty.path().to_str().unwrap()]);
    check(out, "no colour image");
}

#[test]
fn images_and_detections_of_another_size_than_camera_info_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    write_recording(dir.path(), scene("walk in a circle"), 0.0, 2, 0.5, 7);
    let check = |out: std::process::Output, needles: &[&str]| {
        assert_eq!(code(&out), 2, "{}", stderr(&out));
        let err = stderr(&out);
        assert!(needles.iter().all(|n| err.contains(n)), "wanted {needles:?} in: {err}");
        assert!(err.contains("hint: use the camera_info of the stream") && !err.contains("panicked"), "{err}");
        assert_eq!(json_lines(&out).last().unwrap()["exit_code"], 2);
    };
    // Colour frames of 320x180 on a 640x360 camera_info: replayed with drawing, and through the network.
    std::fs::create_dir_all(dir.path().join("color")).unwrap();
    for i in 0..2 {
        image::RgbImage::new(320, 180).save(dir.path().join(format!("color/{i:06}.png"))).unwrap();
    }
    let pics = dir.path().join("annotated");
    let needles = ["color/000000.png", "frame 000000", "320x180", "640x360"];
    check(perceive(dir.path(), &["--annotate", pics.to_str().unwrap()]), &needles);
    check(run(&["perceive", "--json", "--frames", dir.path().to_str().unwrap()]), &needles);
    std::fs::remove_dir_all(dir.path().join("color")).unwrap();
    // Detections recorded at 640x360 against a camera_info of 1280x720.
    let full = crate::synthetic::d435_intrinsics(1.0);
    std::fs::write(dir.path().join("camera_info.yaml"), camera_info_yaml(&full)).unwrap();
    check(perceive(dir.path(), &[]), &["detections.jsonl", "frame 000000", "640x360", "1280x720"]);
}

#[test]
fn a_truncated_colour_frame_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("color")).unwrap();
    std::fs::create_dir_all(dir.path().join("depth")).unwrap();
    let intr = crate::synthetic::d435_intrinsics(1.0);
    std::fs::write(dir.path().join("camera_info.yaml"), camera_info_yaml(&intr)).unwrap();
    let full = std::fs::read(data("images/zidane.jpg")).unwrap();
    for i in 0..2 {
        let bytes = if i == 1 { &full[..full.len() * 6 / 10] } else { &full[..] };
        std::fs::write(dir.path().join(format!("color/{i:06}.jpg")), bytes).unwrap();
        image::ImageBuffer::<image::Luma<u16>, _>::from_pixel(1280, 720, image::Luma([2500u16]))
            .save(dir.path().join(format!("depth/{i:06}.png")))
            .unwrap();
    }
    let out = run(&["perceive", "--json", "--frames", dir.path().to_str().unwrap()]);
    assert_eq!(code(&out), 2, "{}", stderr(&out));
    let err = stderr(&out);
    assert!(
        err.contains("color/000001.jpg: truncated or corrupt JPEG") && err.contains("re-record or remove it"),
        "{err}"
    );
    let lines = json_lines(&out);
    assert_eq!(lines.len(), 2, "frame 000000, then the error: {lines:?}");
    assert_eq!(lines[0]["frame"], "000000");
    assert_eq!(lines[1]["exit_code"], 2);
    assert!(lines[1]["error"].as_str().unwrap().contains("000001.jpg"));
}

#[test]
fn the_bundled_sample_recording_runs() {
    let rec = data("recording");
    let out = perceive(&rec, &[]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    let lines = json_lines(&out);
    assert!(lines.len() >= 30);
    let ids: std::collections::BTreeSet<u64> =
        lines.iter().flat_map(|l| l["people"].as_array().unwrap().iter().map(|p| p["id"].as_u64().unwrap())).collect();
    assert_eq!(ids.len(), 2, "two people, two IDs: {ids:?}");
}

#[test]
#[ignore = "regenerates tests/data/recording: cargo test --test it write_sample_recording -- --ignored"]
fn write_sample_recording() {
    let dir = data("recording");
    let _ = std::fs::remove_dir_all(&dir);
    // Small and quiet enough to keep in the repository: 424x238, 2 mm depth noise at 2 m.
    let noise = crate::synthetic::SensorNoise { depth_coeff: 0.0005, hole_rate: 0.005, ..Default::default() };
    write_recording_with(&dir, scene("two people crossing"), 0.5, 75, 0.33125, 11, noise);
}

#[test]
fn the_example_extrinsics_file_reads() {
    let f = pepper_kit::perception::frames::OutputFrame::from_extrinsics_file(
        &crate::common::root().join("calibration/example-extrinsics.yaml"),
    )
    .unwrap();
    assert_eq!(f.name, "base_link");
    assert!((f.camera_position().z - 1.25).abs() < 1e-6);
}
