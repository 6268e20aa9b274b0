//! Runtime settings (`pepper-kit.toml`): where ONNX Runtime is, which execution provider to
//! use, and every tunable of the perception stages. Every key has a default compiled in, so
//! no file is needed; a file overrides what it names, and command-line flags override the file.
//!
//! The file is taken from `--config FILE`, else `$PEPPER_KIT_CONFIG`, else `./pepper-kit.toml`,
//! else `$XDG_CONFIG_HOME/pepper-kit/config.toml` (`~/.config/...`). Unknown keys are refused.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::perception::decode::DecodeParams;
use crate::perception::fov::FovParams;
use crate::perception::lift::LiftParams;
use crate::perception::orient::OrientParams;
use crate::perception::track::TrackerParams;

/// ONNX Runtime execution providers pepper-kit can ask for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Provider {
    /// NVIDIA TensorRT (the Jetson's fast path; builds an engine on first use).
    Tensorrt,
    /// NVIDIA CUDA.
    Cuda,
    /// The CPU (always available).
    Cpu,
}

impl std::fmt::Display for Provider {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Provider::Tensorrt => "TensorRT",
            Provider::Cuda => "CUDA",
            Provider::Cpu => "CPU",
        })
    }
}

/// TensorRT execution-provider options.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TensorRtSettings {
    pub fp16: bool,
    pub int8: bool,
    /// INT8 calibration table file name (TensorRT's `trt_int8_calibration_table_name`).
    pub int8_calibration_table: Option<String>,
    /// Folder for built engines and the timing cache; building an engine takes minutes, so keep one.
    pub engine_cache: Option<PathBuf>,
    /// Builder workspace in MiB.
    pub workspace_mib: Option<usize>,
    /// The optimisation profile of a dynamic input, `NAME:1x3xHxW` (min = opt = max), so the
    /// engine is built once for the runtime's shape (`trt_profile_{min,opt,max}_shapes`).
    pub profile_shape: Option<String>,
}

impl Default for TensorRtSettings {
    fn default() -> Self {
        TensorRtSettings {
            fp16: true,
            int8: false,
            int8_calibration_table: None,
            engine_cache: None,
            workspace_mib: None,
            profile_shape: None,
        }
    }
}

/// `[onnxruntime]`: the library and how sessions run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RuntimeSettings {
    /// Path of `libonnxruntime.so` (else searched; see `perception::ortlib`).
    pub library: Option<PathBuf>,
    pub provider: Provider,
    /// Intra-op threads (0: ONNX Runtime's choice).
    pub threads: usize,
    /// Let ONNX Runtime's worker threads spin-wait between operators (its own default). Off,
    /// they sleep, and the core they would burn decodes the next frame instead
    /// (`cli::sequence`); on a 2-core CPU that is what lets decoding hide behind the network.
    pub spinning: bool,
    /// Fail when `provider` is not available instead of falling back to the next one.
    pub require_provider: bool,
    pub tensorrt: TensorRtSettings,
}

impl Default for RuntimeSettings {
    fn default() -> Self {
        RuntimeSettings {
            library: None,
            provider: Provider::Cpu,
            threads: 0,
            spinning: false,
            require_provider: false,
            tensorrt: TensorRtSettings::default(),
        }
    }
}

/// `[detect]`: the model and the decoder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectSettings {
    pub model: PathBuf,
    pub conf: f32,
    pub iou: f32,
    pub max_det: usize,
    /// Input size `[width, height]` for models with a dynamic input (multiples of 32); with
    /// `rect`, the bound the image is scaled into.
    pub imgsz: [u32; 2],
    /// With a dynamic model, feed the smallest multiple-of-32 rectangle holding the scaled image
    /// (Ultralytics' `rect`: 640x384 for a 1280x720 frame) instead of the whole `imgsz`.
    /// A static model always gets its fixed size.
    pub rect: bool,
}

impl Default for DetectSettings {
    fn default() -> Self {
        let d = DecodeParams::default();
        DetectSettings {
            model: PathBuf::from("models/yolo11n-pose-dynamic.onnx"),
            conf: d.conf,
            iou: d.iou,
            max_det: d.max_det,
            imgsz: [640, 640],
            rect: true,
        }
    }
}

impl DetectSettings {
    pub fn decode_params(&self) -> DecodeParams {
        DecodeParams { conf: self.conf, iou: self.iou, max_det: self.max_det }
    }
}

/// The whole settings file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Settings {
    pub onnxruntime: RuntimeSettings,
    pub detect: DetectSettings,
    pub lift: LiftParams,
    pub orient: OrientParams,
    pub track: TrackerParams,
    pub fov: FovParams,
    pub frame: crate::perception::frames::FrameSettings,
    pub ros: crate::ros::settings::RosSettings,
    /// `[provision]`: download URLs (mirrors) and the choices of `pepper-kit provision`.
    #[cfg_attr(not(feature = "host"), serde(skip_serializing_if = "toml::Table::is_empty"))]
    pub provision: host_sections::Provision,
    /// `[targets.NAME]`: Jetsons named once, for `--host NAME` of the remote commands.
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub targets: std::collections::BTreeMap<String, host_sections::Target>,
}

/// The technician's sections of the settings file, `[provision]` and `[targets.NAME]`: typed
/// and checked in the host build; the robot's binary (built without the `host` feature) keeps
/// them as written, unchecked and unused, so that one settings file serves both builds.
#[cfg(feature = "host")]
mod host_sections {
    pub type Provision = crate::provision::settings::ProvisionSettings;
    pub type Target = crate::remote::TargetSettings;
    pub fn validate(provision: &Provision) -> Result<(), String> {
        provision.validate()
    }
}

/// See the host build's: here the sections are kept as written.
#[cfg(not(feature = "host"))]
mod host_sections {
    pub type Provision = toml::Table;
    pub type Target = toml::Table;
    pub fn validate(_provision: &Provision) -> Result<(), String> {
        Ok(())
    }
}

impl Settings {
    /// The settings of the geometric stages (lift, orient, track, field of view).
    pub fn perceive_params(&self) -> crate::perception::pipeline::PerceiveParams {
        crate::perception::pipeline::PerceiveParams {
            lift: self.lift.clone(),
            orient: self.orient.clone(),
            track: self.track.clone(),
            fov: self.fov.clone(),
        }
    }

    /// Parses a settings file's text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let settings: Settings = toml::from_str(text).map_err(|e| {
            Error::input(path, format!("not a valid pepper-kit settings file: {}", e.to_string().trim_end()))
                .with_hint("`pepper-kit config show` prints every key with its default")
        })?;
        settings.validate().map_err(|reason| Error::input(path, reason))?;
        Ok(settings)
    }

    /// Checks values that parse but make no sense.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let d = &self.detect;
        if !(0.0..1.0).contains(&d.conf) {
            return Err(format!("detect.conf = {} must be in [0, 1)", d.conf));
        }
        if !(0.0..=1.0).contains(&d.iou) {
            return Err(format!("detect.iou = {} must be in [0, 1]", d.iou));
        }
        self.lift.validate()?;
        self.track.validate()?;
        self.fov.validate()?;
        self.orient.validate()?;
        self.frame.validate()?;
        self.ros.validate()?;
        host_sections::validate(&self.provision)?;
        Ok(())
    }

    /// Loads the settings: an explicit file, else the first default location that exists,
    /// else the built-in defaults.
    pub fn load(explicit: Option<&Path>) -> Result<Self> {
        let path = match explicit {
            Some(p) => Some(p.to_path_buf()),
            None => default_locations().into_iter().find(|p| p.is_file()),
        };
        match path {
            Some(path) => {
                let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
                tracing::debug!(file = %path.display(), "settings loaded");
                Settings::parse(&text, &path)
            }
            None => Ok(Settings::default()),
        }
    }

    /// The settings as a TOML document.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("settings serialise")
    }
}

fn default_locations() -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Some(p) = std::env::var_os("PEPPER_KIT_CONFIG") {
        out.push(PathBuf::from(p));
    }
    out.push(PathBuf::from("pepper-kit.toml"));
    let config_home = std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| Path::new(&h).join(".config")));
    if let Some(dir) = config_home {
        out.push(dir.join("pepper-kit").join("config.toml"));
    }
    out
}

/// Resolves a relative data path (a model) against the current folder, then against the
/// folders above the executable (a checkout's `target/release/..`), then `/opt/pepper-kit`.
pub fn resolve_data_path(path: &Path) -> PathBuf {
    if path.is_absolute() || path.exists() {
        return path.to_path_buf();
    }
    let exe_dirs = std::env::current_exe()
        .ok()
        .map(|e| e.ancestors().skip(1).map(Path::to_path_buf).collect::<Vec<_>>())
        .unwrap_or_default();
    exe_dirs
        .into_iter()
        .chain([PathBuf::from("/opt/pepper-kit")])
        .map(|dir| dir.join(path))
        .find(|p| p.exists())
        .unwrap_or_else(|| path.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_round_trip_through_toml() {
        let s = Settings::default();
        assert_eq!(Settings::parse(&s.to_toml(), Path::new("x.toml")).unwrap(), s);
    }

    #[test]
    fn a_partial_file_overrides_only_what_it_names() {
        let s = Settings::parse("[detect]\nconf = 0.5\n[onnxruntime]\nprovider = \"tensorrt\"\n", Path::new("x.toml"))
            .unwrap();
        assert_eq!(s.detect.conf, 0.5);
        assert_eq!(s.detect.iou, 0.7);
        assert_eq!(s.onnxruntime.provider, Provider::Tensorrt);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_refused_with_the_key() {
        let e = Settings::parse("[detect]\nconfidence = 0.5\n", Path::new("x.toml")).unwrap_err().to_string();
        assert!(e.contains("x.toml") && e.contains("confidence"), "{e}");
        let e = Settings::parse("[detect]\nconf = 1.5\n", Path::new("x.toml")).unwrap_err().to_string();
        assert!(e.contains("detect.conf"), "{e}");
        let e = Settings::parse("[lift]\nradius_px = -1\n", Path::new("x.toml")).unwrap_err().to_string();
        assert!(e.contains("lift.radius_px"), "{e}");
    }
}

/// The precision a TensorRT engine is built in (the runtime's TensorRT provider, `model build`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    Fp16,
    Int8,
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Precision::Fp16 => "fp16",
            Precision::Int8 => "int8",
        })
    }
}
