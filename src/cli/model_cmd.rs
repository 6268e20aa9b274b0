//! `pepper-kit model check`: load a pose model and report its shapes, the provider used and the
//! providers ONNX Runtime really has. In the technician's build also `model check --host` (on
//! the device) and `model build` (the TensorRT engine on a device): [`super::host`]'s
//! `model_device`.

use clap::Subcommand;
use std::path::PathBuf;

#[cfg(feature = "host")]
use super::host::{connect::ConnectArgs, model_device};
use super::{ModelArgs, Output};
use crate::config::Settings;
use crate::error::{Error, Result};
use crate::perception::model::{available_providers, provider_list};

#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// Load the model with ONNX Runtime, check that it is a YOLO pose model and report the
    /// execution providers ONNX Runtime really has; with --host, on the device (its deployed
    /// pepper-kit and /opt/pepper-kit/.venv's ONNX Runtime).
    Check {
        /// The model to check [default: detect.model]; with --host, a path on the device.
        #[arg(value_name = "MODEL")]
        path: Option<PathBuf>,
        #[command(flatten)]
        model: ModelArgs,
        #[cfg(feature = "host")]
        #[command(flatten)]
        connect: ConnectArgs,
    },
    /// Build the TensorRT engine the runtime will use on a Jetson, time it with trtexec, check
    /// its detections against the ONNX model's, and make it active when both pass.
    #[cfg(feature = "host")]
    Build(model_device::BuildArgs),
}

pub fn run(cmd: ModelCommand, settings: &mut Settings, out: &Output) -> Result<()> {
    match cmd {
        #[cfg(feature = "host")]
        ModelCommand::Check { path, model, connect } if !connect.hosts.is_empty() => {
            model_device::check_remote(&connect, path.as_deref(), &model, settings, out)
        }
        ModelCommand::Check { path, mut model, .. } => {
            if path.is_some() {
                model.model = path;
            }
            check_local(&model, settings, out)
        }
        #[cfg(feature = "host")]
        ModelCommand::Build(args) => model_device::build_cmd(args, settings, out),
    }
}

fn check_local(model: &ModelArgs, settings: &mut Settings, out: &Output) -> Result<()> {
    model.apply(settings)?;
    let requested = settings.onnxruntime.provider;
    let available = available_providers(settings.onnxruntime.library.as_deref())?;
    if settings.onnxruntime.require_provider && !available.contains(&requested) {
        out.record(&serde_json::json!({"ok": false, "requested": requested, "available": available}));
        return Err(Error::CheckFailed(format!(
            "{requested} was asked for and this ONNX Runtime has only {}",
            provider_list(&available)
        )));
    }
    let detector = model.detector(settings)?;
    let info = &detector.model.info;
    out.record(&serde_json::json!({"ok": true, "model": info, "requested": requested, "available": available}));
    out.text(format!(
        "{}: YOLO pose model OK\n  input  {} {:?} (fed {}x{}{})\n  output {} {:?}\n  task {}, keypoints {}\n  provider {} (ONNX Runtime {}; available: {})",
        info.path.display(),
        info.input_name,
        info.input_shape,
        info.input_size[0],
        info.input_size[1],
        if info.dynamic { ", dynamic" } else { "" },
        info.output_name,
        info.output_shape,
        info.task.as_deref().unwrap_or("?"),
        info.kpt_shape.as_deref().unwrap_or("?"),
        info.provider,
        info.onnxruntime_library.display(),
        provider_list(&available)
    ));
    Ok(())
}
