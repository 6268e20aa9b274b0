//! The pose model: an Ultralytics YOLOv8-pose or YOLO11-pose ONNX export run by ONNX Runtime,
//! with the execution provider chosen by the settings (TensorRT, CUDA, CPU) and checked at
//! load: input `[1, 3, H, W]` (static, or dynamic with the configured size), output
//! `[1, 56, N]` with N matching the input size. [`Detector`] adds preprocessing and decoding.
//!
//! The input a frame gets is its [`InputShape`]: a static model's fixed size, or for a dynamic
//! model (by default) the smallest stride-32 rectangle holding the image scaled into
//! `detect.imgsz`, as Ultralytics' `predict` does. [`Preprocessor`] fills the input tensor and
//! is its own value so that it can run on another thread than the network; the output is
//! decoded straight from ONNX Runtime's buffer, never copied.

use std::path::{Path, PathBuf};

use image::RgbImage;
use ort::ep::{self, ExecutionProvider};
use ort::session::Session;
use ort::value::TensorRef;
use serde::Serialize;

use super::decode::{DecodeParams, POSE_CHANNELS, decode};
use super::keypoints::Person2D;
use super::letterbox::{Letterbox, Scratch};
use super::ortlib;
use crate::config::{Provider, RuntimeSettings};
use crate::error::{Error, Result};

/// What was loaded, for `model check` and the logs.
#[derive(Clone, Debug, Serialize)]
pub struct ModelInfo {
    pub path: PathBuf,
    pub input_name: String,
    pub input_shape: Vec<i64>,
    pub output_name: String,
    pub output_shape: Vec<i64>,
    /// The size the model is fed, `[width, height]`.
    pub input_size: [u32; 2],
    pub dynamic: bool,
    /// The execution provider that was registered.
    pub provider: Provider,
    pub onnxruntime_library: PathBuf,
    /// Ultralytics metadata, where the export has it.
    pub task: Option<String>,
    pub kpt_shape: Option<String>,
}

/// A loaded pose model.
pub struct PoseModel {
    session: Session,
    pub info: ModelInfo,
    anchors: usize,
}

/// Candidate count of a YOLO head at strides 8, 16 and 32 for a `w x h` input.
pub fn anchors_for(w: u32, h: u32) -> usize {
    [8u32, 16, 32].iter().map(|s| ((w / s) * (h / s)) as usize).sum()
}

fn bad_model(path: &Path, reason: impl Into<String>) -> Error {
    Error::input(path, reason).with_hint(
        "use an Ultralytics pose export, e.g. `yolo export model=yolo11n-pose.pt format=onnx`; the shipped ones are models/yolo11n-pose-dynamic.onnx and models/yolo11n-pose.onnx",
    )
}

fn tensor_shape(outlet: &ort::value::Outlet) -> Option<Vec<i64>> {
    outlet.dtype().tensor_shape().map(|s| s.iter().copied().collect())
}

/// Checks the input shape and returns the size to feed and whether it is dynamic.
fn check_input(path: &Path, shape: &[i64], wanted: [u32; 2]) -> Result<([u32; 2], bool)> {
    let describe = format!("{shape:?}");
    if shape.len() != 4 || !(shape[0] == 1 || shape[0] < 0) || shape[1] != 3 {
        return Err(bad_model(
            path,
            format!("input shape is {describe}, expected [1, 3, height, width] (an RGB image)"),
        ));
    }
    let (h, w) = (shape[2], shape[3]);
    if h > 0 && w > 0 {
        if h % 32 != 0 || w % 32 != 0 {
            return Err(bad_model(path, format!("input size {w}x{h} is not a multiple of the stride 32")));
        }
        return Ok(([w as u32, h as u32], false));
    }
    let [ww, wh] = wanted;
    if ww == 0 || wh == 0 || ww % 32 != 0 || wh % 32 != 0 {
        return Err(Error::usage(format!(
            "the model has a dynamic input size and the configured size {ww}x{wh} is not a multiple of 32"
        ))
        .with_hint("set detect.imgsz (or --imgsz) to multiples of 32, e.g. 640x640 or 640x480"));
    }
    Ok(([ww, wh], true))
}

/// Checks the output shape against a pose head for the input size.
fn check_output(path: &Path, shape: &[i64], size: [u32; 2]) -> Result<()> {
    let describe = format!("{shape:?}");
    if shape.len() != 3 || !(shape[0] == 1 || shape[0] < 0) {
        return Err(bad_model(path, format!("output shape is {describe}, expected [1, 56, N] (a YOLO pose head)")));
    }
    if shape[1] != POSE_CHANNELS as i64 {
        let what = match shape[1] {
            84 => "this looks like a detection model (4 box + 80 class channels), not a pose model".to_string(),
            c if shape[2] == POSE_CHANNELS as i64 + 1 || c == 300 => {
                "this looks like an export with NMS inside (end-to-end); export without `nms=True`".to_string()
            }
            c => format!("{c} channels, expected {POSE_CHANNELS} (4 box + 1 person score + 17 x 3 keypoints)"),
        };
        return Err(bad_model(path, format!("output shape is {describe}: {what}")));
    }
    let expected = anchors_for(size[0], size[1]) as i64;
    if shape[2] > 0 && shape[2] != expected {
        return Err(bad_model(
            path,
            format!("output has {} candidates, but a {}x{} input gives {expected}", shape[2], size[0], size[1]),
        ));
    }
    Ok(())
}

/// Registers the wanted provider on a builder, falling back (with a warning) to the next one:
/// TensorRT, then CUDA, then CPU. Returns the builder and the provider that was registered.
fn register_provider(
    mut builder: ort::session::builder::SessionBuilder,
    settings: &RuntimeSettings,
) -> Result<(ort::session::builder::SessionBuilder, Provider)> {
    let chain: &[Provider] = match settings.provider {
        Provider::Tensorrt => &[Provider::Tensorrt, Provider::Cuda, Provider::Cpu],
        Provider::Cuda => &[Provider::Cuda, Provider::Cpu],
        Provider::Cpu => &[Provider::Cpu],
    };
    for &provider in chain {
        if provider == Provider::Cpu {
            return Ok((builder, Provider::Cpu));
        }
        if !is_available(provider) {
            if settings.require_provider {
                return Err(provider_missing(provider));
            }
            tracing::warn!("the {provider} execution provider is not in this ONNX Runtime build; falling back");
            continue;
        }
        let dispatch = match provider {
            Provider::Tensorrt => {
                let trt = &settings.tensorrt;
                let mut ep = ep::TensorRT::default().with_fp16(trt.fp16).with_int8(trt.int8);
                if let Some(table) = &trt.int8_calibration_table {
                    ep = ep.with_int8_calibration_table_name(table);
                }
                if let Some(cache) = &trt.engine_cache {
                    ep = ep
                        .with_engine_cache(true)
                        .with_engine_cache_path(cache.display())
                        .with_timing_cache(true)
                        .with_timing_cache_path(cache.display());
                }
                if let Some(mib) = trt.workspace_mib {
                    ep = ep.with_max_workspace_size(mib << 20);
                }
                if let Some(shape) = &trt.profile_shape {
                    ep =
                        ep.with_profile_min_shapes(shape).with_profile_opt_shapes(shape).with_profile_max_shapes(shape);
                }
                ep.build().error_on_failure()
            }
            _ => ep::CUDA::default().build().error_on_failure(),
        };
        match builder.with_execution_providers([dispatch]) {
            Ok(b) => return Ok((b, provider)),
            Err(e) if settings.require_provider => {
                return Err(Error::runtime(format!("the {provider} execution provider"), e.to_string())
                    .with_hint("check the provider's libraries (CUDA, TensorRT) on this machine"));
            }
            Err(e) => {
                tracing::warn!("the {provider} execution provider failed to register ({e}); falling back");
                builder = e.recover();
            }
        }
    }
    Ok((builder, Provider::Cpu))
}

/// Whether this ONNX Runtime build has `provider` (the CPU always).
pub fn is_available(provider: Provider) -> bool {
    match provider {
        Provider::Tensorrt => ep::TensorRT::is_available().unwrap_or(false),
        Provider::Cuda => ep::CUDA::is_available().unwrap_or(false),
        Provider::Cpu => true,
    }
}

/// The providers ONNX Runtime's library (loaded from `library`, else searched) really has.
pub fn available_providers(library: Option<&Path>) -> Result<Vec<Provider>> {
    ortlib::init(library)?;
    Ok(available_now())
}

fn provider_missing(provider: Provider) -> Error {
    Error::runtime(
        format!("the {provider} execution provider"),
        format!("not in this ONNX Runtime build (it has: {})", provider_list(&available_now())),
    )
    .with_hint(match provider {
        Provider::Tensorrt => {
            "install a TensorRT-enabled ONNX Runtime (on a Jetson: `pepper-kit provision` with provision.onnxruntime = true puts the pinned onnxruntime-gpu wheel into /opt/pepper-kit/.venv), or ask for another provider"
        }
        _ => "install an ONNX Runtime built with it, or ask for another provider",
    })
}

fn available_now() -> Vec<Provider> {
    [Provider::Tensorrt, Provider::Cuda, Provider::Cpu].into_iter().filter(|p| is_available(*p)).collect()
}

/// `TensorRT, CPU`.
pub fn provider_list(list: &[Provider]) -> String {
    list.iter().map(|p| p.to_string()).collect::<Vec<_>>().join(", ")
}

impl PoseModel {
    /// Loads and checks a pose model. `imgsz` (`[width, height]`) is used for dynamic models.
    pub fn load(path: &Path, settings: &RuntimeSettings, imgsz: [u32; 2]) -> Result<Self> {
        let meta = std::fs::metadata(path)
            .map_err(|e| Error::io(path, e).with_hint("pass --model PATH to a YOLO pose .onnx file"))?;
        if !meta.is_file() {
            return Err(Error::input(path, "not a file").with_hint("pass --model PATH to a YOLO pose .onnx file"));
        }
        let library = ortlib::init(settings.library.as_deref())?;
        let env = ortlib::environment().expect("ONNX Runtime was initialised");
        let rt = |e: ort::Error| Error::runtime("ONNX Runtime", e.to_string());
        let mut builder = Session::builder(env).map_err(rt)?;
        if settings.threads > 0 {
            builder = builder.with_intra_threads(settings.threads).map_err(|e| rt(e.into()))?;
        }
        builder = builder.with_intra_op_spinning(settings.spinning).map_err(|e| rt(e.into()))?;
        builder = builder.with_inter_op_spinning(settings.spinning).map_err(|e| rt(e.into()))?;
        let (mut builder, provider) = register_provider(builder, settings)?;
        let session = builder
            .commit_from_file(path)
            .map_err(|e| bad_model(path, format!("not a valid ONNX model: {}", e.message())))?;

        let (Some(input), Some(output)) = (session.inputs().first(), session.outputs().first()) else {
            return Err(bad_model(path, "the model has no input or no output"));
        };
        let input_shape = tensor_shape(input).ok_or_else(|| bad_model(path, "the input is not a tensor"))?;
        let output_shape = tensor_shape(output).ok_or_else(|| bad_model(path, "the output is not a tensor"))?;
        if input.dtype().tensor_type() != Some(ort::value::TensorElementType::Float32) {
            return Err(bad_model(
                path,
                "the input is not float32 (FP16 and INT8 ONNX exports are not supported; use the FP32 export)",
            ));
        }
        let (input_size, dynamic) = check_input(path, &input_shape, imgsz)?;
        check_output(path, &output_shape, input_size)?;

        let (task, kpt_shape) = match session.metadata() {
            Ok(m) => (m.custom("task"), m.custom("kpt_shape")),
            Err(_) => (None, None),
        };
        if let Some(task) = task.as_deref().filter(|t| *t != "pose") {
            return Err(bad_model(path, format!("the model's task is '{task}', not 'pose'")));
        }
        if let Some(kpt) = kpt_shape.as_deref().filter(|k| k.replace(' ', "") != "[17,3]") {
            return Err(bad_model(path, format!("the model predicts keypoints {kpt}, expected [17, 3] (COCO)")));
        }
        let info = ModelInfo {
            path: path.to_path_buf(),
            input_name: input.name().to_string(),
            input_shape,
            output_name: output.name().to_string(),
            output_shape,
            input_size,
            dynamic,
            provider,
            onnxruntime_library: library.path.clone(),
            task,
            kpt_shape,
        };
        tracing::info!(model = %path.display(), ?provider, size = ?input_size, "pose model loaded");
        Ok(PoseModel { session, anchors: anchors_for(input_size[0], input_size[1]), info })
    }

    /// Runs the network on one preprocessed CHW tensor of `size` (`[width, height]`) and hands
    /// the raw output (`POSE_CHANNELS x anchors`, channel-major) and its anchor count to `f`,
    /// straight from ONNX Runtime's output buffer.
    pub fn run_with<R>(&mut self, tensor: &[f32], size: [u32; 2], f: impl FnOnce(&[f32], usize) -> R) -> Result<R> {
        let [w, h] = size;
        let what = || format!("inference with {}", self.info.path.display());
        let anchors = anchors_for(w, h);
        if tensor.len() != 3 * (w * h) as usize || (!self.info.dynamic && size != self.info.input_size) {
            return Err(Error::runtime(
                what(),
                format!(
                    "a {w}x{h} input ({} values) does not fit the model's input {:?}",
                    tensor.len(),
                    self.info.input_shape
                ),
            ));
        }
        let rt = |e: ort::Error| Error::runtime(what(), e.to_string());
        let input = TensorRef::from_array_view(([1usize, 3, h as usize, w as usize], tensor)).map_err(rt)?;
        let outputs = self.session.run(ort::inputs![input]).map_err(rt)?;
        let (shape, data) = outputs[0].try_extract_tensor::<f32>().map_err(rt)?;
        if shape.len() != 3 || data.len() != POSE_CHANNELS * anchors {
            return Err(Error::runtime(what(), format!("unexpected output shape {shape:?} for a {w}x{h} input")));
        }
        Ok(f(data, anchors))
    }

    /// Number of candidates the model outputs for its configured input size.
    pub fn anchors(&self) -> usize {
        self.anchors
    }
}

/// The input size a frame is given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum InputShape {
    /// Always `[width, height]` (a static model, or a dynamic one with `detect.rect = false`).
    Fixed([u32; 2]),
    /// The smallest `stride`-multiple rectangle holding the image scaled into `bound`.
    Rect { bound: [u32; 2], stride: u32 },
}

impl InputShape {
    /// The shape for a loaded model: a dynamic model with `rect` gets rectangles.
    pub fn for_model(info: &ModelInfo, rect: bool) -> Self {
        if info.dynamic && rect {
            InputShape::Rect { bound: info.input_size, stride: 32 }
        } else {
            InputShape::Fixed(info.input_size)
        }
    }

    /// How a `width` x `height` image maps into this input.
    pub fn letterbox(&self, width: u32, height: u32) -> Letterbox {
        match *self {
            InputShape::Fixed([w, h]) => Letterbox::new(width, height, w, h),
            InputShape::Rect { bound: [w, h], stride } => Letterbox::rect(width, height, w, h, stride),
        }
    }
}

/// A frame ready for the network: its CHW tensor and how it maps back to the image.
#[derive(Clone, Debug, Default)]
pub struct Prepared {
    pub letterbox: Option<Letterbox>,
    pub tensor: Vec<f32>,
}

/// Letterbox, resize and CHW conversion, with its buffers kept between frames.
#[derive(Clone, Debug)]
pub struct Preprocessor {
    pub shape: InputShape,
    scratch: Scratch,
}

impl Preprocessor {
    pub fn new(shape: InputShape) -> Self {
        Preprocessor { shape, scratch: Scratch::default() }
    }

    /// Fills `into` with `image`'s input tensor, reusing its buffer.
    pub fn prepare_into(&mut self, image: &RgbImage, into: &mut Prepared) {
        let lb = self.shape.letterbox(image.width(), image.height());
        into.tensor.resize(lb.tensor_len(), 0.0);
        lb.apply(image.as_raw(), &mut into.tensor, &mut self.scratch);
        into.letterbox = Some(lb);
    }
}

/// Preprocessing, the network and decoding, with buffers reused between frames.
pub struct Detector {
    pub model: PoseModel,
    pub params: DecodeParams,
    preprocessor: Preprocessor,
    prepared: Prepared,
}

impl Detector {
    /// A detector with Ultralytics' `predict` input: rectangles for a dynamic model.
    pub fn new(model: PoseModel, params: DecodeParams) -> Self {
        let shape = InputShape::for_model(&model.info, true);
        Self::with_shape(model, params, shape)
    }

    /// A detector feeding the model `shape` (which must suit it: a static model takes only its size).
    pub fn with_shape(model: PoseModel, params: DecodeParams, shape: InputShape) -> Self {
        Detector { model, params, preprocessor: Preprocessor::new(shape), prepared: Prepared::default() }
    }

    /// A preprocessor like this detector's, e.g. to prepare frames on another thread.
    pub fn preprocessor(&self) -> Preprocessor {
        Preprocessor::new(self.preprocessor.shape)
    }

    /// Letterboxes `image` into the detector's own input tensor and returns the mapping.
    pub fn preprocess(&mut self, image: &RgbImage) -> Letterbox {
        self.preprocessor.prepare_into(image, &mut self.prepared);
        self.prepared.letterbox.expect("just prepared")
    }

    /// Runs the bare network on the tensor last filled by [`Detector::preprocess`], output unread.
    pub fn infer(&mut self) -> Result<()> {
        let Some(lb) = self.prepared.letterbox else {
            return Err(Error::runtime("inference", "no frame was preprocessed"));
        };
        self.model.run_with(&self.prepared.tensor, [lb.dst_w, lb.dst_h], |_, _| ())
    }

    /// The network and decoding of a prepared frame, decoded straight from the output buffer.
    pub fn detect_prepared(&mut self, prepared: &Prepared) -> Result<Vec<Person2D>> {
        let Some(lb) = prepared.letterbox else {
            return Err(Error::runtime("inference", "the frame was not preprocessed"));
        };
        let params = self.params;
        self.model.run_with(&prepared.tensor, [lb.dst_w, lb.dst_h], |out, anchors| decode(out, anchors, &lb, &params))
    }

    /// The raw output of the tensor last filled by [`Detector::preprocess`], copied (for tests
    /// and the benchmark of the decoder).
    pub fn raw_output(&mut self) -> Result<Vec<f32>> {
        let Some(lb) = self.prepared.letterbox else {
            return Err(Error::runtime("inference", "no frame was preprocessed"));
        };
        self.model.run_with(&self.prepared.tensor, [lb.dst_w, lb.dst_h], |out, _| out.to_vec())
    }

    /// The whole detection of one image.
    pub fn detect(&mut self, image: &RgbImage) -> Result<Vec<Person2D>> {
        let mut prepared = std::mem::take(&mut self.prepared);
        self.preprocessor.prepare_into(image, &mut prepared);
        let result = self.detect_prepared(&prepared);
        self.prepared = prepared;
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn anchor_counts() {
        assert_eq!(anchors_for(640, 640), 8400);
        assert_eq!(anchors_for(640, 480), 6300);
        assert_eq!(anchors_for(640, 384), 5040);
    }

    #[test]
    fn input_shapes_and_the_reused_tensor() {
        let fixed = InputShape::Fixed([640, 640]);
        let rect = InputShape::Rect { bound: [640, 640], stride: 32 };
        assert_eq!((fixed.letterbox(1280, 720).dst_w, fixed.letterbox(1280, 720).dst_h), (640, 640));
        assert_eq!((rect.letterbox(1280, 720).dst_w, rect.letterbox(1280, 720).dst_h), (640, 384));
        let mut pre = Preprocessor::new(rect);
        let mut prepared = Prepared::default();
        let frame = RgbImage::from_pixel(1280, 720, image::Rgb([255, 0, 0]));
        pre.prepare_into(&frame, &mut prepared);
        assert_eq!(prepared.tensor.len(), 3 * 640 * 384);
        let buffer = prepared.tensor.as_ptr();
        pre.prepare_into(&RgbImage::from_pixel(1280, 720, image::Rgb([0, 0, 255])), &mut prepared);
        assert_eq!(prepared.tensor.as_ptr(), buffer, "the same buffer is filled again");
        // Blue plane, a pixel inside the image (row 12 is the first image row).
        assert_eq!(prepared.tensor[2 * 640 * 384 + 12 * 640], 1.0);
        assert_eq!(prepared.tensor[12 * 640], 0.0);
        assert_eq!(prepared.tensor[0], 114.0 / 255.0);
    }

    #[test]
    fn shape_checks_name_the_problem() {
        let p = Path::new("m.onnx");
        assert_eq!(check_input(p, &[1, 3, 640, 640], [320, 320]).unwrap(), ([640, 640], false));
        assert_eq!(check_input(p, &[-1, 3, -1, -1], [640, 480]).unwrap(), ([640, 480], true));
        assert!(check_input(p, &[-1, 3, -1, -1], [500, 500]).is_err());
        assert!(check_input(p, &[1, 1, 640, 640], [640, 640]).is_err());
        assert!(check_output(p, &[1, 56, 8400], [640, 640]).is_ok());
        let detect = check_output(p, &[1, 84, 8400], [640, 640]).unwrap_err().to_string();
        assert!(detect.contains("detection model"), "{detect}");
        assert!(check_output(p, &[1, 56, 6300], [640, 640]).is_err());
        assert!(check_output(p, &[1, 300, 57], [640, 640]).unwrap_err().to_string().contains("NMS"));
    }
}
