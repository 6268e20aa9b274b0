//! Benchmarks of the perception stages and of `cad build`, on this machine:
//! `cargo bench --bench perception` (markdown tables on stdout; docs/performance.md has the
//! figures). Each stage runs many times; the median and the 90th percentile are reported.
//!
//! - preprocessing of a 1280x720 frame (letterbox, resize, CHW float), rect and square;
//! - the bare network (`session.run`, output not copied) on the CPU, rect (640x384, the
//!   dynamic model, the default) and square (640x640, the static model);
//! - decoding and NMS of its output;
//! - lift + orient + track + field of view for 1 and for 10 people (simulated scene);
//! - **the whole frame as a user runs it**: a sequence of 1280x720 JPEG and PNG files (made
//!   once in target/bench-frames from the sample photos, shifted and cropped so each differs)
//!   through the code `pepper-kit detect` runs ([`pepper_kit::cli::sequence`]): file decoding,
//!   preprocessing, the network, decode + NMS, then lift/orient/track/FOV; one thread, and
//!   pipelined (decoding a frame ahead on a second thread); also with ONNX Runtime's threads
//!   spinning, and with the network on one core (the other left to the worker, as on the
//!   Jetson, whose network runs on the GPU). Frames per second against
//!   `1 / session.run`, the two timed in turns within each pass ([`Interleaved`]), with a
//!   control that times the bare network against itself the same way. The goal's two
//!   configurations (rect, pipelined, JPEG and PNG) and the control get [`GOAL_PASSES`] more
//!   passes, and their pooled ratios a 95 % interval (a bootstrap over the passes);
//! - two stand-ins for the read-ahead worker in those same rounds ([`StandIn`]): one that only
//!   computes and one that only streams memory, each for as long as a JPEG's decoding, to tell
//!   which of the two slows the network;
//! - rect against square: the people found on the two sample photos (count, box IoU,
//!   keypoint distances) and the speed gain;
//! - Ultralytics' own `predict` on the same sequences (benches/ultralytics_predict.py) when a
//!   Python with `ultralytics` is found: `$PEPPER_KIT_ULTRALYTICS_PYTHON`, else
//!   target/bench-venv/bin/python;
//! - building the four CAD parts.

#[path = "../tests/it/synthetic/mod.rs"]
#[allow(dead_code)]
mod synthetic;

use std::hint::black_box;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

use image::RgbImage;
use pepper_kit::cli::sequence::{AHEAD, Spares, detect_images_ahead};
use pepper_kit::config::Settings;
use pepper_kit::perception::ahead::run_ahead;
use pepper_kit::perception::decode::{decode, iou};
use pepper_kit::perception::depth::{DepthData, DepthImage};
use pepper_kit::perception::frames::OutputFrame;
use pepper_kit::perception::model::{Detector, InputShape, PoseModel, Prepared};
use pepper_kit::perception::pipeline::{PerceiveParams, Perceiver};
use pepper_kit::perception::{Person2D, model::anchors_for};
use synthetic::body::Pose;
use synthetic::{SensorNoise, Simulator, at, d435_intrinsics};

/// The rect input with ONNX Runtime's threads spinning between operators.
const SPINNING: &str = "rect 640x384, spinning threads";
/// The rect input with the network on one intra-op thread, leaving the other core to the
/// worker, as the Jetson's GPU leaves its CPU cores: what pipelining gives when a core is free.
const ONE_CORE: &str = "rect 640x384, network on 1 core";

/// CPU time a stand-in worker spends on each frame ([`stand_in_pass`]): about a JPEG's decoding.
const STAND_IN_MS: f64 = 5.0;

/// What a stand-in for the read-ahead worker does with each frame's [`STAND_IN_MS`] of CPU
/// time, in place of reading a file: which of the two slows the network on the other core.
#[derive(Clone, Copy, PartialEq)]
enum StandIn {
    /// Arithmetic in registers: CPU time and nothing else.
    Computing,
    /// Copying between two 6 MiB buffers: memory traffic, as decoding a 1280x720 frame writes
    /// 2.7 MB of image and 2.9 MB of tensor.
    StreamingMemory,
}

impl StandIn {
    fn name(self) -> &'static str {
        match self {
            StandIn::Computing => "rect 640x384, a stand-in worker computing 5 ms",
            StandIn::StreamingMemory => "rect 640x384, a stand-in worker streaming memory 5 ms",
        }
    }
}

/// Frames in each benchmark sequence.
const FRAMES: usize = 60;
/// Timed passes over each sequence (pooled; the median and lowest pass are reported too).
const PASSES: usize = 7;
/// More passes of the goal's two configurations (the default rect input, pipelined, JPEG and
/// PNG) and of the control, after the others: a pass's ratio spreads by about 0.04 on this
/// machine, and a 0.95 goal met by a few percent needs the pooled figure's 95 % interval
/// narrower than the +-0.02 that 7 passes can give (+-0.01 measured with 7 + 24).
const GOAL_PASSES: usize = 24;
/// Resamples of the passes for the pooled ratio's 95 % interval.
const RESAMPLES: usize = 4000;

struct Timing {
    name: String,
    median_ms: f64,
    p90_ms: f64,
    runs: usize,
}

fn time(name: &str, runs: usize, mut f: impl FnMut()) -> Timing {
    for _ in 0..runs.div_ceil(10) {
        f(); // warm up
    }
    let mut ms: Vec<f64> = (0..runs)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1000.0
        })
        .collect();
    ms.sort_by(f64::total_cmp);
    Timing { name: name.to_string(), median_ms: ms[runs / 2], p90_ms: ms[runs * 9 / 10], runs }
}

/// `n` people standing in two rows, facing the camera at various angles.
fn crowd(n: usize) -> Vec<Pose> {
    (0..n)
        .map(|i| {
            Pose::standing(
                at(2.0 + (i % 2) as f32 * 1.2, -1.2 + 2.4 * i as f32 / n.max(2) as f32),
                180.0 - 15.0 * i as f32,
                170.0 - 15.0 * i as f32,
            )
        })
        .collect()
}

fn median(v: &[f64]) -> f64 {
    percentile(v, 0.5)
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn percentile(v: &[f64], q: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v[((v.len() as f64 * q) as usize).min(v.len() - 1)]
}

/// Frame `i` of the sequence, 1280x720: zidane.jpg shifted (even frames), or a window of
/// bus.jpg scaled up (odd frames), each a little different from the last.
fn make_frame(i: usize, zidane: &RgbImage, bus: &RgbImage) -> RgbImage {
    if i.is_multiple_of(2) {
        let (dx, dy) = ((i * 37 % 161) as i64 - 80, (i * 23 % 61) as i64 - 30);
        RgbImage::from_fn(1280, 720, |x, y| {
            let sx = (x as i64 + dx).clamp(0, zidane.width() as i64 - 1) as u32;
            let sy = (y as i64 + dy).clamp(0, zidane.height() as i64 - 1) as u32;
            *zidane.get_pixel(sx, sy)
        })
    } else {
        // A 16:9 window of the bus photo, 810 wide, sliding down it.
        let top = (i * 29 % (1080 - 456)) as u32;
        let window = image::imageops::crop_imm(bus, 0, top, 810, 456).to_image();
        image::imageops::resize(&window, 1280, 720, image::imageops::FilterType::Triangle)
    }
}

/// The frame sequences as JPEG and PNG files in target/bench-frames (made once).
fn frame_files(root: &Path) -> [(&'static str, PathBuf, Vec<PathBuf>); 2] {
    let zidane = image::open(root.join("tests/data/images/zidane.jpg")).expect("zidane.jpg").to_rgb8();
    let bus = image::open(root.join("tests/data/images/bus.jpg")).expect("bus.jpg").to_rgb8();
    ["jpg", "png"].map(|ext| {
        let dir = root.join("target/bench-frames").join(ext);
        std::fs::create_dir_all(&dir).expect("target/bench-frames");
        let paths: Vec<PathBuf> = (0..FRAMES).map(|i| dir.join(format!("{i:06}.{ext}"))).collect();
        for (i, path) in paths.iter().enumerate() {
            if !path.is_file() {
                let frame = make_frame(i, &zidane, &bus);
                let tmp = path.with_extension(format!("tmp.{ext}"));
                frame.save(&tmp).expect("writing a frame");
                std::fs::rename(&tmp, path).expect("writing a frame");
            }
        }
        (if ext == "jpg" { "JPEG" } else { "PNG" }, dir, paths)
    })
}

/// Frames in each timed stretch of a pass; the bare network runs between two stretches.
const STRETCH: usize = 12;
/// Bare runs timed between two stretches (after one more that is not: see [`Interleaved`]).
const BARE_BETWEEN: usize = 6;

/// The frame and the bare network, timed in turns within one pass. This machine's speed drifts
/// by 10-20 % within seconds (a virtual machine), so a pass of 2 s against bare runs before and
/// after it cannot resolve a 5 % goal: the same bare network timed that way as a "sequence"
/// gave 0.83-1.12 of itself. Instead the pass is cut into stretches of [`STRETCH`] frames with
/// [`BARE_BETWEEN`] bare runs after each, so both see the same fraction of a second.
///
/// The worker keeps running ahead across the bare runs: it is [`AHEAD`]
/// frames ahead when a stretch starts, as in the steady state of a long sequence. During the
/// first bare run after a stretch it finishes the frame it had in hand; that run's excess over
/// the mean of the bare runs after it is the stretch's work and is counted to the stretch. The
/// first frame of a pass (the worker starting up) is left out. Both figures are means (time
/// over count): a mean against a median would count the network's slow outliers against the
/// frame only.
#[derive(Default)]
struct Interleaved {
    frames_seen: usize,
    counted: usize,
    stretch_s: f64,
    bare_ms: Vec<f64>,
    since: Option<Instant>,
}

impl Interleaved {
    /// After each frame: closes the stretch every [`STRETCH`] frames (and at the last frame).
    fn after_frame(&mut self, det: &mut Detector, total: usize) {
        self.frames_seen += 1;
        let in_stretch = self.frames_seen - 1;
        if self.frames_seen != 1 && !in_stretch.is_multiple_of(STRETCH) && self.frames_seen != total {
            return;
        }
        let elapsed = self.since.map(|t| t.elapsed().as_secs_f64());
        let spill = time_one(det);
        let block: Vec<f64> = (0..BARE_BETWEEN).map(|_| time_one(det)).collect();
        if let Some(s) = elapsed {
            self.stretch_s += s + (spill - mean(&block)) / 1000.0;
            self.counted = in_stretch; // frames 2 ..= frames_seen
        }
        self.bare_ms.extend(block);
        self.since = Some(Instant::now());
    }

    /// The pass's frames and bare runs, to be pooled with other passes'.
    fn totals(&self) -> Totals {
        Totals {
            frames: self.counted as f64,
            frame_s: self.stretch_s,
            bare_ms: self.bare_ms.iter().sum(),
            bare_runs: self.bare_ms.len() as f64,
        }
    }
}

/// What a pass adds to a pool: the frames counted and their time, the bare runs and theirs.
#[derive(Clone, Copy, Default)]
struct Totals {
    frames: f64,
    frame_s: f64,
    bare_ms: f64,
    bare_runs: f64,
}

impl Totals {
    fn add(self, o: Totals) -> Totals {
        Totals {
            frames: self.frames + o.frames,
            frame_s: self.frame_s + o.frame_s,
            bare_ms: self.bare_ms + o.bare_ms,
            bare_runs: self.bare_runs + o.bare_runs,
        }
    }

    /// Frames per second, the mean bare session.run (ms), and their product.
    fn figures(self) -> (f64, f64, f64) {
        let (fps, bare) = (self.frames / self.frame_s, self.bare_ms / self.bare_runs);
        (fps, bare, fps * bare / 1000.0)
    }
}

/// The 95 % interval of the pooled `fps x session.run` of `passes`: the passes resampled with
/// replacement (a bootstrap, with a fixed seed), each resample pooled like the passes themselves.
fn pooled_interval(passes: &[Totals]) -> (f64, f64) {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(95);
    let ratios: Vec<f64> = (0..RESAMPLES)
        .map(|_| {
            let pool =
                (0..passes.len()).fold(Totals::default(), |t, _| t.add(passes[rng.random_range(0..passes.len())]));
            pool.figures().2
        })
        .collect();
    (percentile(&ratios, 0.025), percentile(&ratios, 0.975))
}

/// One configuration's passes: each pass's totals, and all their bare runs.
#[derive(Default)]
struct Passes {
    each: Vec<Totals>,
    bare_ms: Vec<f64>,
    people: usize,
}

impl Passes {
    /// Adds a pass that found `people`.
    fn add(&mut self, pass: Interleaved, people: usize) {
        self.each.push(pass.totals());
        self.bare_ms.extend(pass.bare_ms);
        self.people = people;
    }

    fn figures(&self) -> Configuration {
        let (fps, bare_ms, ratio) = self.each.iter().copied().fold(Totals::default(), Totals::add).figures();
        let ratios: Vec<f64> = self.each.iter().map(|t| t.figures().2).collect();
        let (median_pass, lowest_pass) = (median(&ratios), percentile(&ratios, 0.0));
        let interval = pooled_interval(&self.each);
        Configuration {
            fps,
            bare_ms,
            ratio,
            interval,
            passes: ratios.len(),
            people: self.people,
            median_pass,
            lowest_pass,
        }
    }
}

/// One configuration's figures over all its passes.
struct Configuration {
    fps: f64,
    /// Mean bare session.run between the stretches.
    bare_ms: f64,
    /// `fps x session.run`, pooled, and its 95 % interval over the passes.
    ratio: f64,
    interval: (f64, f64),
    passes: usize,
    people: usize,
    /// The ratio's median and lowest pass.
    median_pass: f64,
    lowest_pass: f64,
}

/// One bare session.run on the detector's own tensor (ms).
fn time_one(det: &mut Detector) -> f64 {
    let t = Instant::now();
    det.infer().unwrap();
    t.elapsed().as_secs_f64() * 1000.0
}

/// One pass of `pepper-kit detect`'s loop over `paths` (`ahead` 0: one thread), with
/// lift/orient/track/FOV after each frame and the bare network on `image` timed between the
/// stretches; returns the figures and the people found.
fn sequence_pass(det: &mut Detector, image: &RgbImage, paths: &[PathBuf], ahead: usize) -> (Interleaved, usize) {
    let intr = d435_intrinsics(1.0);
    let depth =
        DepthImage { width: 1280, height: 720, data: DepthData::U16 { data: vec![2500; 1280 * 720], scale: 0.001 } };
    let mut perceiver = Perceiver::new(PerceiveParams::default(), intr, OutputFrame::default());
    let (mut people, mut stamp) = (0, 0.0);
    let mut timing = Interleaved::default();
    det.preprocess(image); // the bare network's tensor; the sequence's tensors are the worker's
    let failed = detect_images_ahead(det, paths, ahead, |det, path, result| match result {
        Ok((_, found)) => {
            people += found.len();
            stamp += 1.0 / 30.0;
            black_box(perceiver.process("f", stamp, &found, &depth).unwrap());
            timing.after_frame(det, paths.len());
            ControlFlow::Continue(())
        }
        Err(e) => ControlFlow::Break(format!("{}: {e}", path.display())),
    });
    if let Some(e) = failed {
        panic!("the benchmark sequence failed: {e}");
    }
    (timing, people)
}

/// This thread's CPU time (ms).
fn thread_cpu_ms() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 * 1e3 + ts.tv_nsec as f64 / 1e6
}

/// A pipelined pass like [`sequence_pass`]'s, but the worker, instead of reading files, does
/// `load` for [`STAND_IN_MS`] of its CPU time and hands over a copy of `image`'s tensor.
fn stand_in_pass(det: &mut Detector, image: &RgbImage, load: StandIn) -> Interleaved {
    let mut template = Prepared::default();
    det.preprocessor().prepare_into(image, &mut template);
    det.preprocess(image);
    let (back, spare) = Spares::default().split();
    let (mut from, mut to) = (vec![1u8; 6 << 20], vec![0u8; 6 << 20]);
    let mut timing = Interleaved::default();
    let template = &template;
    run_ahead(
        0..FRAMES,
        AHEAD,
        move |_| {
            let (start, mut x) = (thread_cpu_ms(), 0u64);
            while thread_cpu_ms() - start < STAND_IN_MS {
                if load == StandIn::Computing {
                    for i in 0..2000 {
                        x = black_box(x.wrapping_mul(6364136223846793005).wrapping_add(i));
                    }
                } else {
                    to.copy_from_slice(&from);
                    std::mem::swap(&mut from, &mut to);
                }
            }
            let mut prepared = spare.try_recv().unwrap_or_default();
            prepared.clone_from(template);
            prepared
        },
        |prepared| {
            black_box(det.detect_prepared(&prepared).unwrap());
            let _ = back.send(prepared);
            timing.after_frame(det, FRAMES);
            ControlFlow::<()>::Continue(())
        },
    );
    timing
}

/// The method's own spread: the bare network itself as the "frame", timed as [`sequence_pass`]
/// times a sequence (interleaved), and as a pass between bare runs before and after it.
fn control_pass(det: &mut Detector, image: &RgbImage) -> (Interleaved, f64) {
    det.preprocess(image);
    let mut timing = Interleaved::default();
    for _ in 0..FRAMES {
        det.infer().unwrap();
        timing.after_frame(det, FRAMES);
    }
    let mut around = bare_runs(det, image, 8);
    let t = Instant::now();
    for _ in 0..FRAMES {
        det.infer().unwrap();
    }
    let pass_fps = FRAMES as f64 / t.elapsed().as_secs_f64();
    around.extend(bare_runs(det, image, 8));
    (timing, pass_fps * median(&around) / 1000.0)
}

/// A control pass added to the control's passes (interleaved) and whole-pass ratios.
fn add_control_pass(control: &mut (Passes, Vec<f64>), det: &mut Detector, image: &RgbImage) {
    let (interleaved, pass) = control_pass(det, image);
    control.0.add(interleaved, 0);
    control.1.push(pass);
}

/// The bare network: `session.run` on a preprocessed zidane frame, output not read.
fn bare_runs(det: &mut Detector, image: &RgbImage, runs: usize) -> Vec<f64> {
    det.preprocess(image);
    det.infer().unwrap(); // warm up
    (0..runs).map(|_| time_one(det)).collect()
}

/// Pairs the people of `a` and `b` greedily by box IoU; for each pair, the IoU, the largest
/// and mean distances (px) of the keypoints both score >= 0.5, and the lower person score.
fn agreement(a: &[Person2D], b: &[Person2D]) -> Vec<(f32, f32, f32, f32)> {
    let mut used = vec![false; b.len()];
    a.iter()
        .filter_map(|p| {
            let (j, q) = b
                .iter()
                .enumerate()
                .filter(|(j, _)| !used[*j])
                .max_by(|x, y| iou(&p.bbox, &x.1.bbox).total_cmp(&iou(&p.bbox, &y.1.bbox)))?;
            used[j] = true;
            let d: Vec<f32> = p
                .keypoints
                .iter()
                .zip(&q.keypoints)
                .filter(|(k, l)| k[2] >= 0.5 && l[2] >= 0.5)
                .map(|(k, l)| ((k[0] - l[0]).powi(2) + (k[1] - l[1]).powi(2)).sqrt())
                .collect();
            let max = d.iter().copied().fold(0.0, f32::max);
            let mean = if d.is_empty() { 0.0 } else { d.iter().sum::<f32>() / d.len() as f32 };
            Some((iou(&p.bbox, &q.bbox), max, mean, p.score.min(q.score)))
        })
        .collect()
}

/// Ultralytics' predict over `dir`, through benches/ultralytics_predict.py, when a Python with
/// `ultralytics` is there: (frames per second, people in the last pass) or why not.
fn ultralytics(root: &Path, python: &Path, model: &Path, dir: &Path) -> Result<(f64, u64, String), String> {
    let out = std::process::Command::new(python)
        .arg(root.join("benches/ultralytics_predict.py"))
        .arg(model)
        .arg(dir)
        .arg("1")
        .output()
        .map_err(|e| format!("{} does not run: {e}", python.display()))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        return Err(format!("ultralytics_predict.py failed: {}", err.lines().last().unwrap_or("")));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = text
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str(l).ok())
        .ok_or_else(|| format!("no JSON from ultralytics_predict.py: {text}"))?;
    Ok((
        v["fps"].as_f64().unwrap_or(f64::NAN),
        v["people"].as_u64().unwrap_or(0),
        v["ultralytics"].as_str().unwrap_or("?").to_string(),
    ))
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut results = Vec::new();
    let mut sequence_table = Vec::new();
    let mut sequence_notes = Vec::new();
    let mut notes = Vec::new();

    // The network and the stages around it, on zidane.jpg (1280x720).
    let image = image::open(root.join("tests/data/images/zidane.jpg")).expect("zidane.jpg").to_rgb8();
    let settings = Settings::default();
    let static_path = root.join("models/yolo11n-pose.onnx");
    let load = |name: &str| PoseModel::load(&root.join(name), &settings.onnxruntime, [640, 640]);
    match (load("models/yolo11n-pose-dynamic.onnx"), load("models/yolo11n-pose.onnx")) {
        (Ok(dynamic), Ok(fixed)) => {
            let params = settings.detect.decode_params();
            let mut rect = Detector::new(dynamic, params);
            let mut square = Detector::with_shape(fixed, params, InputShape::Fixed([640, 640]));
            results.push(time("preprocess 1280x720 -> 640x384 (rect: letterbox, resize, CHW)", 200, || {
                black_box(rect.preprocess(&image));
            }));
            results.push(time("preprocess 1280x720 -> 640x640 (square)", 200, || {
                black_box(square.preprocess(&image));
            }));
            let lb = square.preprocess(&image);
            let raw = square.raw_output().unwrap();
            results.push(time("decode 1x56x8400 + NMS", 200, || {
                black_box(decode(&raw, anchors_for(640, 640), &lb, &params));
            }));

            // The whole frame over the sequences. Other work on the machine comes and goes, so
            // each pass is paired with the bare network measured just before it.
            let files = frame_files(root);
            for (kind, _, paths) in &files {
                results.push(time(&format!("read + decode a 1280x720 {kind} file"), 40, || {
                    black_box(image::open(&paths[1]).unwrap().into_rgb8());
                }));
            }
            let python = std::env::var_os("PEPPER_KIT_ULTRALYTICS_PYTHON")
                .map(PathBuf::from)
                .unwrap_or_else(|| root.join("target/bench-venv/bin/python"));
            // The rect detector with other ONNX Runtime settings: its own default, spinning
            // threads (`onnxruntime.spinning = true`), and one intra-op thread.
            let rect_with = |runtime: pepper_kit::config::RuntimeSettings| {
                let model = PoseModel::load(&root.join("models/yolo11n-pose-dynamic.onnx"), &runtime, [640, 640]);
                Detector::new(model.expect("the dynamic model loaded above"), params)
            };
            let mut spin =
                rect_with(pepper_kit::config::RuntimeSettings { spinning: true, ..settings.onnxruntime.clone() });
            let mut single =
                rect_with(pepper_kit::config::RuntimeSettings { threads: 1, ..settings.onnxruntime.clone() });
            let mut passes: std::collections::BTreeMap<(&str, &str, &str), Passes> = Default::default();
            let mut ultra: std::collections::BTreeMap<&str, (Vec<f64>, u64, String)> = Default::default();
            let mut ultra_error = None;
            for (_, _, paths) in &files {
                for det in [&mut rect, &mut square, &mut spin, &mut single] {
                    sequence_pass(det, &image, paths, AHEAD); // warm up
                }
            }
            let mut control: (Passes, Vec<f64>) = Default::default();
            // Round robin: every configuration once per round, so that they all see the same
            // load; within a pass, frames and bare runs take turns (see `Interleaved`).
            for _ in 0..PASSES {
                add_control_pass(&mut control, &mut rect, &image);
                for (kind, dir, paths) in &files {
                    for (input, det) in [
                        ("rect 640x384", &mut rect),
                        ("square 640x640", &mut square),
                        (SPINNING, &mut spin),
                        (ONE_CORE, &mut single),
                    ] {
                        for (mode, ahead) in [("one thread", 0), ("pipelined", AHEAD)] {
                            let (timing, n) = sequence_pass(det, &image, paths, ahead);
                            passes.entry((*kind, input, mode)).or_default().add(timing, n);
                        }
                    }
                    if python.is_file() && ultra_error.is_none() {
                        match ultralytics(root, &python, &static_path, dir) {
                            Ok((u, people, version)) => {
                                let e = ultra.entry(*kind).or_default();
                                e.0.push(u);
                                (e.1, e.2) = (people, version);
                            }
                            Err(e) => ultra_error = Some(e),
                        }
                    }
                }
            }
            // The goal's two configurations, the control and the two stand-in workers, more
            // rounds (see GOAL_PASSES), in turns as above.
            let stand_ins = [StandIn::Computing, StandIn::StreamingMemory];
            for round in 0..GOAL_PASSES {
                let slots = 1 + files.len() + stand_ins.len();
                for k in 0..slots {
                    match (k + round) % slots {
                        0 => add_control_pass(&mut control, &mut rect, &image),
                        f if f <= files.len() => {
                            let (kind, _, paths) = &files[f - 1];
                            let (timing, n) = sequence_pass(&mut rect, &image, paths, AHEAD);
                            passes.entry((*kind, "rect 640x384", "pipelined")).or_default().add(timing, n);
                        }
                        f => {
                            let load = stand_ins[f - 1 - files.len()];
                            let timing = stand_in_pass(&mut rect, &image, load);
                            passes.entry(("none", load.name(), "pipelined")).or_default().add(timing, 0);
                        }
                    }
                }
            }
            let fps: std::collections::BTreeMap<_, _> = passes.iter().map(|(k, v)| (*k, v.figures())).collect();
            for input in ["rect 640x384", "square 640x640", SPINNING, ONE_CORE] {
                // The bare runs of all the input's passes, both files and both modes.
                let v: Vec<f64> = passes
                    .iter()
                    .filter(|((_, i, _), _)| *i == input)
                    .flat_map(|(_, p)| p.bare_ms.iter().copied())
                    .collect();
                let name = format!("network alone (bare session.run), {input}, CPU");
                results.push(Timing { name, median_ms: median(&v), p90_ms: percentile(&v, 0.9), runs: v.len() });
            }
            for ((kind, input, mode), c) in &fps {
                sequence_table.push(format!(
                    "| {kind} | {input} | {mode} | {:.2} | {:.1} | {:.2} | {:.3} | {:.3} | {:.3} | {} |",
                    c.fps,
                    c.bare_ms,
                    1000.0 / c.bare_ms,
                    c.ratio,
                    c.median_pass,
                    c.lowest_pass,
                    c.people
                ));
            }
            let spread = |v: &[f64]| {
                format!("median {:.3}, lowest {:.3}, highest {:.3}", median(v), percentile(v, 0.0), percentile(v, 1.0))
            };
            let met: Vec<String> = fps
                .iter()
                .filter(|((kind, input, mode), _)| {
                    *mode == "pipelined" && *kind != "none" && ![SPINNING, ONE_CORE].contains(input)
                })
                .map(|((kind, input, _), c)| {
                    format!(
                        "{kind} {input} {:.3}{} (95 % interval {:.3}-{:.3}, {} passes)",
                        c.ratio,
                        if c.ratio >= 0.95 { "" } else { " (missed)" },
                        c.interval.0,
                        c.interval.1,
                        c.passes
                    )
                })
                .collect();
            sequence_notes.push(format!(
                "\nGoal fps >= 0.95 x (1 / session.run), pipelined, all passes pooled: {}.",
                met.join(", ")
            ));
            let free_core: Vec<String> = ["JPEG", "PNG"]
                .iter()
                .map(|kind| format!("{kind} {:.3}", fps[&(*kind, ONE_CORE, "pipelined")].ratio))
                .collect();
            let stand_in_figures: Vec<String> = stand_ins
                .iter()
                .map(|load| {
                    let c = &fps[&("none", load.name(), "pipelined")];
                    format!("{} {:.3} (95 % interval {:.3}-{:.3})", load.name(), c.ratio, c.interval.0, c.interval.1)
                })
                .collect();
            sequence_notes.push(format!(
                "Stand-ins for the worker, no files ({GOAL_PASSES} passes, pooled): {}.",
                stand_in_figures.join("; ")
            ));
            sequence_notes.push(format!(
                "The same with a core left free ({ONE_CORE}, pipelined, pooled): {}.",
                free_core.join(", ")
            ));
            let c = control.0.figures();
            let per_pass: Vec<f64> = control.0.each.iter().map(|t| t.figures().2).collect();
            sequence_notes.push(format!(
                "Control, the bare network itself as the frame (1.000 if the method were exact), {} passes: timed as above, pooled {:.3} (95 % interval {:.3}-{:.3}), per pass {}; as a whole pass (mean) against the median of bare runs before and after it {}.",
                c.passes,
                c.ratio,
                c.interval.0,
                c.interval.1,
                spread(&per_pass),
                spread(&control.1)
            ));

            // Rect against square on the two sample photos.
            for name in ["bus.jpg", "zidane.jpg"] {
                let photo = image::open(root.join("tests/data/images").join(name)).expect("sample photo").to_rgb8();
                let (a, b) = (rect.detect(&photo).unwrap(), square.detect(&photo).unwrap());
                let pairs = agreement(&a, &b);
                // People both inputs score >= 0.5, and all of them (the unsure ones move more).
                let sure: Vec<_> = pairs.iter().filter(|p| p.3 >= 0.5).collect();
                let min_iou = |v: &[&(f32, f32, f32, f32)]| v.iter().map(|p| p.0).fold(1.0, f32::min);
                let max_kp = sure.iter().map(|p| p.1).fold(0.0, f32::max);
                let mean_kp = sure.iter().map(|p| p.2).sum::<f32>() / sure.len().max(1) as f32;
                let lb = rect.preprocess(&photo);
                notes.push(format!(
                    "| {name} ({}x{}) | {}x{} | {} | {} | {:.3} ({}) | {:.3} | {max_kp:.2} | {mean_kp:.2} |",
                    photo.width(),
                    photo.height(),
                    lb.dst_w,
                    lb.dst_h,
                    a.len(),
                    b.len(),
                    min_iou(&sure),
                    sure.len(),
                    min_iou(&pairs.iter().collect::<Vec<_>>()),
                ));
            }
            let gain = |kind: &str| {
                let r = fps[&(kind, "rect 640x384", "pipelined")].fps;
                let s = fps[&(kind, "square 640x640", "pipelined")].fps;
                format!("{kind}: rect {r:.2} fps, square {s:.2} fps, x{:.2}", r / s)
            };
            notes.push(format!("\nSpeed gain of rect over square (pipelined): {}; {}.", gain("JPEG"), gain("PNG")));

            // Ultralytics' own predict on the static model, same sequences, same rounds.
            for (kind, (u, people, version)) in &ultra {
                let u = median(u);
                let ours = fps[&(*kind, "rect 640x384", "pipelined")].fps;
                let ours_square = fps[&(*kind, "square 640x640", "pipelined")].fps;
                sequence_table.push(format!(
                    "| {kind} | Ultralytics {version} predict, square 640x640 | stream | {u:.2} | | | | | | {people} |"
                ));
                notes.push(format!(
                    "pepper-kit against Ultralytics predict, {kind}: x{:.2} (default, rect), x{:.2} (square, same model).",
                    ours / u,
                    ours_square / u
                ));
            }
            if let Some(e) = ultra_error {
                notes.push(format!("Ultralytics predict: not measured: {e}"));
            } else if !python.is_file() {
                notes.push(format!(
                    "Ultralytics predict: not measured: no Python with ultralytics at {} (set PEPPER_KIT_ULTRALYTICS_PYTHON; docs/performance.md says how to make one).",
                    python.display()
                ));
            }
        }
        (Err(e), _) | (_, Err(e)) => eprintln!("skipping the network stages: {e}"),
    }

    // Post-processing only, on simulated scenes.
    for n in [1, 10] {
        let intr = d435_intrinsics(1.0);
        let mut sim = Simulator::new(intr, SensorNoise::default(), 1);
        let frame = sim.frame(&crowd(n), false, 5.0);
        let mut perceiver = Perceiver::new(PerceiveParams::default(), intr, OutputFrame::default());
        let mut stamp = 0.0;
        let label = format!(
            "lift + orient + track + FOV, {n} {} ({} detected)",
            if n == 1 { "person" } else { "people" },
            frame.detections.len()
        );
        results.push(time(&label, 2000, || {
            stamp += 1.0 / 30.0;
            black_box(perceiver.process("f", stamp, &frame.detections, &frame.depth).unwrap());
        }));
    }

    let kit = pepper_kit::kit::Kit::builtin();
    results.push(time("cad build (all four parts)", 10, || {
        black_box(pepper_kit::cad::build_all(&kit));
    }));

    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".to_string());
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    println!("Machine: {cpu}, {cores} cores; release build.\n");
    println!("| stage | median (ms) | p90 (ms) | runs |\n|---|---|---|---|");
    for r in &results {
        println!("| {} | {:.3} | {:.3} | {} |", r.name, r.median_ms, r.p90_ms, r.runs);
    }
    if !sequence_table.is_empty() {
        println!(
            "\nThe whole frame over {FRAMES} files of 1280x720 (decode file, preprocess, network, decode + NMS, lift/orient/track/FOV); fps over stretches of {STRETCH} frames, session.run timed between them ({BARE_BETWEEN} runs each); fps, session.run and their product over all passes pooled ({PASSES}; {} for the goal's two pipelined rect 640x384 rows), and the product's median and lowest pass:\n",
            PASSES + GOAL_PASSES
        );
        println!(
            "| files | input | mode | fps | session.run (ms) | 1 / session.run | fps x session.run | median pass | lowest pass | people |\n|---|---|---|---|---|---|---|---|---|---|"
        );
        for row in sequence_table.iter().chain(&sequence_notes) {
            println!("{row}");
        }
        println!(
            "\nRect (dynamic model) against square (static model) on the sample photos (keypoints both score >= 0.5, of the people scored >= 0.5):\n"
        );
        println!(
            "| photo | rect input | people, rect | people, square | smallest box IoU, people scored >= 0.5 (how many) | smallest box IoU, all | largest keypoint distance (px) | mean keypoint distance (px) |\n|---|---|---|---|---|---|---|---|"
        );
    }
    for n in &notes {
        println!("{n}");
    }
}
