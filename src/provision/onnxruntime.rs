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
//!
//! With `provision.onnxruntime_from_source`, the same venv gets a wheel built on the device from
//! ONNX Runtime's pinned source with `--use_tensorrt` (provisioning/onnxruntime-source.toml,
//! scripts/build-onnxruntime.sh, run as a job): for JetPack 5, whose newest wheel is older than
//! this pepper-kit's ONNX Runtime. The build needs CUDA 11.8 or newer; a CUDA newer than the
//! JetPack's own runs on its `cuda-compat` libraries, which the runtime's unit is pointed at
//! (`/etc/pepper-kit/cuda.env`). Checked by the build's stamp and the wheel's `.dist-info`.

use std::collections::BTreeMap;

use serde::Deserialize;

use super::job::Job;
use super::{Action, Ctx, Plan};
use crate::error::{Error, Result};
use crate::perception::ortlib::MIN_ORT_VERSION;

const PINS: &str = include_str!("../../provisioning/onnxruntime.toml");
const SOURCE_PIN: &str = include_str!("../../provisioning/onnxruntime-source.toml");
const BUILD_SCRIPT: &str = include_str!("../../provisioning/scripts/build-onnxruntime.sh");
/// The runtime unit's optional environment file: the CUDA compat libraries of an upgraded CUDA.
pub const CUDA_ENV: &str = "/etc/pepper-kit/cuda.env";
/// A rough duration of the source build on an Orin Nano 8 GB (`--parallel 2`); not measured.
const SOURCE_BUILD_MIN: u32 = 240;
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

/// ONNX Runtime's pinned source (provisioning/onnxruntime-source.toml).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SourcePin {
    pub version: String,
    pub url: String,
    #[serde(rename = "ref")]
    pub git_ref: String,
    pub commit: String,
    /// The oldest CUDA the build takes, `11.8`.
    pub min_cuda: String,
    /// The oldest GCC major version.
    pub min_gcc: u32,
    /// The pip requirement line of the build's CMake, with its hash.
    pub cmake_requirement: String,
}

/// The shipped source pin.
pub fn source_pin() -> SourcePin {
    toml::from_str(SOURCE_PIN).expect("provisioning/onnxruntime-source.toml parses")
}

/// `11.8` -> (11, 8).
fn major_minor(v: &str) -> Option<(u32, u32)> {
    let mut it = v.split('.').map(|p| p.parse::<u32>().ok());
    Some((it.next()??, it.next()??))
}

/// A CUDA toolkit installed on the device, from its Debian packages.
#[derive(Clone, Debug, PartialEq)]
pub struct Cuda {
    pub version: (u32, u32),
    /// `cuda-compat-X-Y` is installed too (the newer driver libraries an upgraded CUDA runs on).
    pub compat: bool,
}

impl Cuda {
    pub fn home(&self) -> String {
        format!("/usr/local/cuda-{}.{}", self.version.0, self.version.1)
    }
}

/// The CUDA toolkits of a `dpkg-query -W -f '${Package}\n'` listing: one per `cuda-nvcc-X-Y`.
pub fn installed_cudas(packages: &str) -> Vec<Cuda> {
    let names: Vec<&str> = packages.lines().map(str::trim).collect();
    let version = |name: &str, prefix: &str| {
        let (x, y) = name.strip_prefix(prefix)?.split_once('-')?;
        Some((x.parse().ok()?, y.parse().ok()?))
    };
    let mut out: Vec<Cuda> = names
        .iter()
        .filter_map(|n| version(n, "cuda-nvcc-"))
        .map(|v| Cuda { version: v, compat: names.iter().any(|n| version(n, "cuda-compat-") == Some(v)) })
        .collect();
    out.sort_by_key(|c| c.version);
    out
}

/// The CUDA to build with: the newest at least `min` that runs here, natively (`native`, the
/// JetPack's own) or on its compat libraries; else why none does.
pub fn choose_cuda(cudas: &[Cuda], min: (u32, u32), native: Option<(u32, u32)>) -> Result<Cuda, String> {
    let fmt = |v: (u32, u32)| format!("{}.{}", v.0, v.1);
    if let Some(c) = cudas.iter().rev().find(|c| c.version >= min && (Some(c.version) == native || c.compat)) {
        return Ok(c.clone());
    }
    let have: Vec<String> = cudas.iter().map(|c| fmt(c.version)).collect();
    let have = if have.is_empty() { "none (no cuda-nvcc package)".to_string() } else { have.join(", ") };
    match cudas.iter().rev().find(|c| c.version >= min) {
        Some(c) => Err(format!(
            "CUDA {} is installed without cuda-compat-{}-{}, the libraries it needs on this JetPack's driver",
            fmt(c.version),
            c.version.0,
            c.version.1
        )),
        None => Err(format!("it needs CUDA {} or newer; this Jetson has {have}", fmt(min))),
    }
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
    let from_source = ctx.wanted.provision.onnxruntime_from_source;
    if !ctx.wanted.provision.onnxruntime && !from_source {
        return Ok(Plan::skip("provision.onnxruntime is off in the settings"));
    }
    let Some(major) = ctx.facts.l4t_major() else { return Ok(Plan::skip("not a Jetson")) };
    let pins = pins(ctx)?;
    let pin = pins.get(&format!("r{major}")).ok_or_else(|| {
        Error::usage(format!("no onnxruntime-gpu wheel is pinned for L4T r{major}"))
            .with_hint("add an [rNN] entry to provisioning/onnxruntime.toml (or provision.onnxruntime_pins) with its URL and SHA-256")
    })?;
    if from_source {
        return source_plan(ctx, pin);
    }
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

/// The source build of [`source_pin`] with the release's Python (`pin`'s), and its JetPack's own
/// CUDA (`pin.cuda`).
fn source_plan(ctx: &mut Ctx, pin: &Pin) -> Result<Plan> {
    let src = source_pin();
    let min = major_minor(&src.min_cuda).expect("min_cuda is X.Y");
    let refuse = |why: String| {
        let (x, y) = min;
        Error::usage(format!("ONNX Runtime {} cannot be built from source on this Jetson: {why}", src.version)).with_hint(
            format!(
                "install NVIDIA's CUDA upgrade for Jetson with its compat libraries (`apt-get install cuda-toolkit-{x}-{y} \
                 cuda-compat-{x}-{y}` from NVIDIA's CUDA repository for Jetson; NVIDIA's blog \"Simplifying CUDA Upgrades \
                 for NVIDIA Jetson Users\"), or flash JetPack 6, whose onnxruntime-gpu wheel is pinned"
            ),
        )
    };
    let listing = ctx.host.run(&["dpkg-query", "-W", "-f", "${Package}\\n"])?;
    let listing = listing.stdout_str();
    let mut cudas = installed_cudas(&listing);
    let native = major_minor(&pin.cuda);
    // A dry run before the packages step: nvidia-jetpack, which it installs, brings the JetPack's CUDA.
    if let (true, false, Some(v)) = (cudas.is_empty(), listing.lines().any(|l| l.trim() == "nvidia-jetpack"), native) {
        cudas.push(Cuda { version: v, compat: false });
    }
    let cuda = choose_cuda(&cudas, min, native).map_err(refuse)?;
    let home = cuda.home();
    let mut deps = vec![
        "build-essential",
        "git",
        "python3-venv",
        "python3-dev",
        "python3-numpy",
        "python3-setuptools",
        "python3-wheel",
        "libopenblas-dev",
    ];
    let gcc = format!("g++-{}", src.min_gcc);
    if ctx.facts.os_version == "20.04" {
        deps.push(&gcc);
    }
    let mut plan = super::steps::apt(ctx, &deps)?;
    let env = if Some(cuda.version) == native {
        String::new()
    } else {
        let (x, y) = cuda.version;
        format!(
            "# CUDA {x}.{y} runs on its compat libraries on this JetPack's driver.\nLD_LIBRARY_PATH={home}/compat\n"
        )
    };
    plan.merge(super::steps::file(ctx, CUDA_ENV, &env, 0o644, "root", "root", false)?);
    let dist = format!("{VENV}/lib/python{}/site-packages/onnxruntime_gpu-{}.dist-info", pin.python, src.version);
    let stamp = format!("onnxruntime={} commit={} cuda={home}", src.version, src.commit);
    let check = super::steps::strings(&[
        "sh",
        "-c",
        "[ \"$(cat /opt/pepper-kit/stamps/onnxruntime 2>/dev/null)\" = \"$1\" ] || { echo \"the last build was not $1\"; exit 1; }; \
         [ -d \"$2\" ] || { echo \"$2 is missing\"; exit 1; }",
        "check-onnxruntime",
        &stamp,
        &dist,
    ]);
    let script = format!("{}/provisioning/build-onnxruntime.sh", super::steps::KIT_DIR);
    let cmake = format!("{}\n", src.cmake_requirement);
    let mut build = super::steps::build(
        ctx,
        &[
            ("fetch-pinned.sh", super::steps::FETCH_PINNED, 0o755),
            ("build-onnxruntime.sh", BUILD_SCRIPT, 0o755),
            ("onnxruntime-cmake.txt", &cmake, 0o644),
        ],
        check,
        Job::new(
            "onnxruntime",
            super::steps::strings(&[
                "bash",
                &script,
                &src.url,
                &src.git_ref,
                &src.commit,
                &src.version,
                &home,
                &src.min_gcc.to_string(),
            ]),
        ),
    )?;
    if build.actions.iter().any(|a| matches!(a, Action::Job(_))) {
        build.expected_minutes = Some(SOURCE_BUILD_MIN);
    }
    plan.merge(build);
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

    #[test]
    fn the_source_pin_is_a_full_commit_with_a_hashed_cmake() {
        let p = source_pin();
        assert_eq!((p.version.as_str(), p.git_ref.as_str()), ("1.20.0", "v1.20.0"));
        assert!(p.commit.len() == 40 && p.commit.bytes().all(|b| b.is_ascii_hexdigit()));
        assert!(version_at_least(&p.version, MIN_ORT_VERSION), "the build must be loadable by this pepper-kit");
        let hash = p.cmake_requirement.split("--hash=sha256:").nth(1).unwrap();
        assert_eq!(hash.len(), 64);
    }

    #[test]
    fn the_cuda_to_build_with_is_the_newest_that_runs_here() {
        let listing = "cuda-nvcc-11-4\ncuda-compat-11-8\nnvidia-jetpack\ncuda-nvcc-11-8\ncuda-nvcc-12-2\n";
        let cudas = installed_cudas(listing);
        assert_eq!(
            cudas.iter().map(|c| (c.version, c.compat)).collect::<Vec<_>>(),
            [((11, 4), false), ((11, 8), true), ((12, 2), false)]
        );
        // 12.2 has no compat package on a JetPack 5 driver: 11.8 is chosen.
        assert_eq!(choose_cuda(&cudas, (11, 8), Some((11, 4))).unwrap().home(), "/usr/local/cuda-11.8");
        // JetPack 5 as shipped: 11.4 only.
        let e = choose_cuda(&installed_cudas("cuda-nvcc-11-4\n"), (11, 8), Some((11, 4))).unwrap_err();
        assert!(e.contains("needs CUDA 11.8 or newer; this Jetson has 11.4"), "{e}");
        // An upgrade without its compat libraries is named.
        let e = choose_cuda(&installed_cudas("cuda-nvcc-11-4\ncuda-nvcc-11-8\n"), (11, 8), Some((11, 4))).unwrap_err();
        assert!(e.contains("CUDA 11.8 is installed without cuda-compat-11-8"), "{e}");
        // JetPack 6's own 12.6 needs no compat.
        let c = choose_cuda(&installed_cudas("cuda-nvcc-12-6\n"), (11, 8), Some((12, 6))).unwrap();
        assert_eq!((c.version, c.compat), ((12, 6), false));
    }
}
