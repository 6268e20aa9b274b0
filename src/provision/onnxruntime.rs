//! The `onnxruntime` step: ONNX Runtime with the TensorRT and CUDA providers in
//! `/opt/pepper-kit/.venv`, from the onnxruntime-gpu wheel pinned per JetPack in
//! provisioning/onnxruntime.toml (or `provision.onnxruntime_pins`).
//!
//! The venv is made with the device's own `python3 -m venv` (Ubuntu's `python3-venv`); the wheel
//! is downloaded with curl under `/opt/pepper-kit/provisioning`, its SHA-256 checked against the
//! pin (a mismatch deletes the download and installs nothing), then installed by the venv's pip
//! from the file, `--no-deps --no-index`: the runtime only loads `capi/libonnxruntime.so` and
//! the provider libraries beside it, so numpy and the wheel's other Python dependencies are
//! not needed. Installed when the venv holds the pinned version's `.dist-info`.

use std::collections::BTreeMap;

use serde::Deserialize;

use super::{Action, Ctx, Plan};
use crate::error::{Error, Result};
use crate::perception::ortlib::MIN_ORT_VERSION;

const PINS: &str = include_str!("../../provisioning/onnxruntime.toml");
/// The venv the runtime's library search looks in.
pub const VENV: &str = "/opt/pepper-kit/.venv";
const DOWNLOADS: &str = "/opt/pepper-kit/provisioning";

/// One JetPack's wheel.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Pin {
    pub jetpack: String,
    /// `3.8`: the device's Python, which the wheel's tags must match.
    pub python: String,
    pub cuda: String,
    pub tensorrt: String,
    pub package: String,
    pub version: String,
    pub wheel: String,
    pub url: String,
    /// Empty when no published hash was found: provision then refuses to install it.
    #[serde(default)]
    pub sha256: String,
    pub source: String,
}

/// Pins by L4T major release (`r35`, `r36`).
pub type Pins = BTreeMap<String, Pin>;

/// Parses a pins file.
pub fn parse(text: &str) -> std::result::Result<Pins, String> {
    toml::from_str(text).map_err(|e| e.to_string())
}

/// The shipped pins.
pub fn shipped() -> Pins {
    parse(PINS).expect("provisioning/onnxruntime.toml parses")
}

fn version_at_least(version: &str, min: &str) -> bool {
    let nums = |v: &str| v.split('.').map(|p| p.parse::<u32>().unwrap_or(0)).collect::<Vec<_>>();
    nums(version) >= nums(min)
}

/// What makes a pin unusable: an empty or malformed hash, a non-https URL, a wheel whose tags
/// do not match the Python, a version this build of pepper-kit cannot load.
pub fn pin_problems(pin: &Pin) -> Vec<String> {
    let mut p = Vec::new();
    if pin.sha256.len() != 64 || !pin.sha256.bytes().all(|b| b.is_ascii_hexdigit() && !b.is_ascii_uppercase()) {
        p.push(format!("{} has no SHA-256 pinned (64 lower-case hex digits)", pin.wheel));
    }
    if !pin.url.starts_with("https://")
        || super::settings::check_url(&pin.url).is_err()
        || !pin.url.ends_with(&pin.wheel)
    {
        p.push(format!("the URL {:?} is not an https link to {}", pin.url, pin.wheel));
    }
    let tag = format!("-cp{}-", pin.python.replace('.', ""));
    if !pin.wheel.contains(&tag) || !pin.wheel.ends_with("linux_aarch64.whl") {
        p.push(format!("{} is not a CPython {} wheel for aarch64", pin.wheel, pin.python));
    }
    if !pin.wheel.starts_with(&format!("{}-{}-", pin.package.replace('-', "_"), pin.version)) {
        p.push(format!("{} is not {} {}", pin.wheel, pin.package, pin.version));
    }
    if !version_at_least(&pin.version, MIN_ORT_VERSION) {
        p.push(format!(
            "{} {} is older than ONNX Runtime {MIN_ORT_VERSION}, the oldest this pepper-kit loads",
            pin.package, pin.version
        ));
    }
    if pin.source.trim().is_empty() {
        p.push(format!("{} names no source", pin.wheel));
    }
    p
}

fn pins(ctx: &Ctx) -> Result<Pins> {
    match &ctx.wanted.provision.onnxruntime_pins {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
            parse(&text).map_err(|e| Error::input(path, e))
        }
        None => Ok(shipped()),
    }
}

/// The `onnxruntime` step.
pub fn plan(ctx: &mut Ctx) -> Result<Plan> {
    if !ctx.wanted.provision.onnxruntime {
        return Ok(Plan::skip("provision.onnxruntime is off in the settings"));
    }
    let Some(major) = ctx.facts.l4t_major() else { return Ok(Plan::skip("not a Jetson")) };
    let pins = pins(ctx)?;
    let pin = pins.get(&format!("r{major}")).ok_or_else(|| {
        Error::usage(format!("no onnxruntime-gpu wheel is pinned for L4T r{major}"))
            .with_hint("add an [rNN] entry to provisioning/onnxruntime.toml (or provision.onnxruntime_pins) with its URL and SHA-256")
    })?;
    let problems = pin_problems(pin);
    if !problems.is_empty() {
        return Err(Error::usage(format!("the onnxruntime-gpu pin for L4T r{major}: {}", problems.join("; "))).with_hint(
            "pin a wheel with its published SHA-256 (the Jetson AI Lab index's links carry #sha256=), or build ONNX Runtime from source with --use_tensorrt and pin that",
        ));
    }
    let dist = format!(
        "{VENV}/lib/python{}/site-packages/{}-{}.dist-info",
        pin.python,
        pin.package.replace('-', "_"),
        pin.version
    );
    if ctx.host.run(&["test", "-d", &dist])?.success() {
        return Ok(Plan::unchanged());
    }
    let mut plan = super::steps::apt(ctx, &["python3-venv"])?;
    let python = format!("{VENV}/bin/python");
    if !ctx.host.run(&["test", "-x", &python])?.success() {
        plan.add(format!("no venv at {VENV}"), [Action::run(&["python3", "-m", "venv", VENV])]);
    }
    let wheel = format!("{DOWNLOADS}/{}", pin.wheel);
    let sums = format!("{wheel}.sha256");
    plan.add(
        format!("{} {} is not installed in {VENV}", pin.package, pin.version),
        [
            Action::run(&["install", "-d", "-m", "0755", "--", DOWNLOADS]),
            Action::Write {
                path: sums.clone(),
                content: format!("{}  {wheel}\n", pin.sha256).into_bytes(),
                mode: 0o644,
                owner: "root".into(),
                group: "root".into(),
            },
            Action::run(&["curl", "-fsSL", "--retry", "3", "-o", &wheel, &pin.url]),
            // A download that is not the pinned file is deleted: nothing of it gets installed.
            Action::run(&[
                "sh",
                "-c",
                "sha256sum --check --strict \"$1\" || { rm -f -- \"$2\"; exit 1; }",
                "sh",
                &sums,
                &wheel,
            ]),
            Action::run(&[&python, "-m", "pip", "install", "--no-deps", "--no-index", "--", &wheel]),
            Action::run(&["rm", "-f", "--", &wheel, &sums]),
        ],
    );
    Ok(plan)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_pins_cover_both_jetpacks_with_url_hash_and_source() {
        let pins = shipped();
        for (key, python) in [("r35", "3.8"), ("r36", "3.10")] {
            let p = &pins[key];
            assert_eq!(p.python, python);
            assert_eq!(p.sha256.len(), 64, "{key}");
            assert!(p.url.starts_with("https://") && p.url.ends_with(&p.wheel), "{key}");
            assert!(!p.source.is_empty());
            // The devpi index puts the hash's first 15 digits in the path: URL and hash agree.
            let path_hash: String = p.url.split("/+f/").nth(1).unwrap().split('/').take(2).collect();
            assert!(p.sha256.starts_with(&path_hash), "{key}: {path_hash} vs {}", p.sha256);
        }
        assert!(pin_problems(&pins["r36"]).is_empty(), "{:?}", pin_problems(&pins["r36"]));
        // JetPack 5's newest published wheel is too old for this build's ONNX Runtime API: said, not hidden.
        assert!(pin_problems(&pins["r35"]).iter().any(|p| p.contains("older than ONNX Runtime 1.20")));
    }

    #[test]
    fn a_pin_without_a_hash_or_with_the_wrong_python_is_refused() {
        let good = shipped()["r36"].clone();
        assert!(pin_problems(&Pin { sha256: String::new(), ..good.clone() })[0].contains("no SHA-256"));
        assert!(pin_problems(&Pin { sha256: "AB".repeat(32), ..good.clone() })[0].contains("no SHA-256"));
        assert!(pin_problems(&Pin { python: "3.8".into(), ..good.clone() })[0].contains("not a CPython 3.8 wheel"));
        assert!(!pin_problems(&Pin { url: "http://x/".into(), ..good }).is_empty());
    }
}
