//! The robot's binary: pepper-kit cross-built for aarch64 without the `host` feature
//! (tests/cross-build.sh, once per test run, or the file `PEPPER_KIT_AARCH64_BIN` names), read
//! by `deploy::elf` (held to binutils' readelf) and run under qemu's user-mode emulator in
//! Debian's aarch64 sysroot: `--version`, `config show`, and `detect` with ONNX Runtime's own
//! aarch64 library (target/aarch64-ort, from PyPI's wheel by tests/setup.sh) agreeing with this
//! machine's build on the same photo. And the glibc trap: Debian's plain cross gcc links a
//! program needing GLIBC_2.34, which the check refuses for JetPack 5.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use pepper_kit::deploy::elf::{Machine, check_runs_on, elf_requirements, glibc_version, read_requirements};
use serde_json::Value;

use crate::common::{code, data, json_lines, require_tool, root, run, stderr, stdout};

/// Debian's aarch64 sysroot (libc6-arm64-cross, libstdc++6-arm64-cross): the dynamic loader and
/// the libraries qemu gives the binary.
const SYSROOT: &str = "/usr/aarch64-linux-gnu";
/// JetPack 5 (Ubuntu 20.04) and JetPack 6 (Ubuntu 22.04).
const JETPACK5_GLIBC: (u32, u32) = (2, 31);
const JETPACK6_GLIBC: (u32, u32) = (2, 35);

/// The robot's binary, built once.
fn binary() -> &'static Path {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| {
        if let Some(p) = std::env::var_os("PEPPER_KIT_AARCH64_BIN") {
            let p = PathBuf::from(p);
            assert!(p.is_file(), "PEPPER_KIT_AARCH64_BIN={} is not a file", p.display());
            return p;
        }
        let out = Command::new("bash").arg(root().join("tests/cross-build.sh")).output().expect("bash runs");
        assert!(out.status.success(), "tests/cross-build.sh failed:\n{}", stderr(&out));
        root().join(stdout(&out).trim())
    })
}

/// The aarch64 ONNX Runtime library tests/setup.sh unpacked.
fn aarch64_ort() -> PathBuf {
    let dir = root().join("target/aarch64-ort");
    let lib = std::fs::read_dir(&dir)
        .ok()
        .and_then(|d| d.flatten().map(|e| e.path()).find(|p| p.to_string_lossy().contains("libonnxruntime.so.")));
    lib.unwrap_or_else(|| panic!("no libonnxruntime.so.* in {}: run bash tests/setup.sh", dir.display()))
}

/// An arm64 kernel's /proc/cpuinfo (arch/arm64/kernel/cpuinfo.c's layout) for a Jetson Orin's
/// Cortex-A78AE (implementer 0x41 Arm, part 0xd42), one block per CPU of this machine. qemu 7.2
/// passes the host's x86 /proc/cpuinfo through, and ONNX Runtime's cpuinfo dereferences NULL
/// on a file without ARM fields: the detect runs see this one, bound over /proc/cpuinfo.
fn arm_cpuinfo() -> &'static Path {
    static FILE: OnceLock<PathBuf> = OnceLock::new();
    FILE.get_or_init(|| {
        let cpus = std::fs::read_dir("/sys/devices/system/cpu")
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().strip_prefix("cpu").is_some_and(|n| n.parse::<u32>().is_ok()))
            .count();
        let text: String = (0..cpus)
            .map(|i| {
                format!(
                    "processor\t: {i}\nBogoMIPS\t: 62.50\nFeatures\t: fp asimd evtstrm aes pmull sha1 sha2 crc32 atomics \
                     fphp asimdhp cpuid asimdrdm lrcpc dcpop asimddp uscat ilrcpc flagm paca pacg\nCPU implementer\t: 0x41\n\
                     CPU architecture: 8\nCPU variant\t: 0x0\nCPU part\t: 0xd42\nCPU revision\t: 1\n\n"
                )
            })
            .collect();
        let path = root().join("target/aarch64-ort/cpuinfo");
        std::fs::write(&path, text).unwrap();
        path
    })
}

/// Runs the robot's binary under qemu at the repository root; with `ort`, in a mount namespace
/// that shows [`arm_cpuinfo`] as /proc/cpuinfo.
fn qemu(args: &[&str], ort: Option<&Path>) -> Output {
    require_tool("qemu-aarch64-static", "qemu-user-static");
    let mut cmd = match ort {
        Some(_) => {
            let mut c = Command::new("unshare");
            c.args(["-m", "--propagation", "private", "sh", "-c", "mount --bind \"$0\" /proc/cpuinfo && exec \"$@\""]);
            c.arg(arm_cpuinfo()).arg("qemu-aarch64-static");
            c
        }
        None => Command::new("qemu-aarch64-static"),
    };
    cmd.args(["-L", SYSROOT]).arg(binary()).args(args).current_dir(root());
    cmd.env_remove("PEPPER_KIT_CONFIG").env_remove("VIRTUAL_ENV").env_remove("ORT_DYLIB_PATH");
    if let Some(lib) = ort {
        cmd.env("ORT_DYLIB_PATH", lib);
    }
    cmd.output().expect("qemu-aarch64-static runs")
}

/// `version = "..."` of Cargo.toml's [package], read from the file.
fn cargo_toml_version() -> String {
    let text = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    let line = text.lines().find(|l| l.starts_with("version = ")).expect("a version line");
    line.trim_start_matches("version = ").trim_matches('"').to_string()
}

/// The newest GLIBC_X.Y `readelf -V` lists as needed, and the `NEEDED` libraries of `readelf -d`.
fn readelf(path: &Path) -> (Option<(u32, u32)>, Vec<String>) {
    require_tool("readelf", "binutils");
    let run = |flag: &str| {
        let o = Command::new("readelf").args([flag, "--wide"]).arg(path).output().expect("readelf runs");
        assert!(o.status.success(), "readelf {flag} {}: {}", path.display(), stderr(&o));
        stdout(&o)
    };
    let versions = run("-V");
    let needs = versions.split("'.gnu.version_r'").nth(1).unwrap_or("");
    let max = needs.split_whitespace().filter_map(glibc_version).max();
    let libs = run("-d")
        .lines()
        .filter(|l| l.contains("(NEEDED)"))
        .filter_map(|l| Some(l.split('[').nth(1)?.trim_end_matches(']').to_string()))
        .collect();
    (max, libs)
}

#[test]
fn the_robot_binary_is_aarch64_needs_glibc_2_31_at_most_and_no_libssl() {
    let info = read_requirements(binary()).unwrap();
    assert_eq!(info.machine, Machine::Aarch64);
    let (max, libs) = readelf(binary());
    assert_eq!(info.max_glibc, max, "the reader and readelf disagree");
    let need = info.max_glibc.expect("a dynamically linked binary needs some glibc version");
    assert!(need <= JETPACK5_GLIBC, "needs glibc {need:?}: {:?}", info.needs);
    check_runs_on(&info, "aarch64", JETPACK5_GLIBC).unwrap();
    check_runs_on(&info, "aarch64", JETPACK6_GLIBC).unwrap();
    let err = check_runs_on(&info, "x86_64", (2, 36)).unwrap_err();
    assert!(err.contains("built for aarch64, but the device is x86_64"), "{err}");
    // What JetPack 5 and 6 both have: no OpenSSL (1.1 on one, 3 on the other), no libstdc++.
    for lib in &libs {
        assert!(
            [
                "libc.so.6",
                "libm.so.6",
                "libdl.so.2",
                "libpthread.so.0",
                "librt.so.1",
                "libgcc_s.so.1",
                "ld-linux-aarch64.so.1"
            ]
            .contains(&lib.as_str()),
            "the robot's binary needs {lib} ({libs:?})"
        );
    }
}

/// A small threaded Rust program for aarch64 linked by Debian 12's cross gcc (glibc 2.36), in `dir`.
pub fn gcc_linked_program(dir: &Path) -> PathBuf {
    require_tool("aarch64-linux-gnu-gcc", "gcc-aarch64-linux-gnu");
    let src = dir.join("threads.rs");
    std::fs::write(&src, "fn main() { let t = std::thread::spawn(|| 6 * 7); println!(\"{}\", t.join().unwrap()); }\n")
        .unwrap();
    let exe = dir.join("threads");
    let built = Command::new("rustc")
        .args([
            "--edition",
            "2021",
            "--target",
            "aarch64-unknown-linux-gnu",
            "-C",
            "linker=aarch64-linux-gnu-gcc",
            "-o",
        ])
        .arg(&exe)
        .arg(&src)
        .output()
        .expect("rustc runs");
    assert!(built.status.success(), "rustc: {}", stderr(&built));
    exe
}

/// The mutation: the same kind of program linked by Debian 12's aarch64 gcc (glibc 2.36)
/// instead of zig at 2.31 needs GLIBC_2.34 (pthread_create moved into libc) and is refused for
/// JetPack 5, though it runs here (qemu gives it the 2.36 sysroot) and on JetPack 6.
#[test]
fn a_program_linked_by_debians_cross_gcc_is_refused_for_jetpack_5() {
    let dir = tempfile::tempdir().unwrap();
    let exe = gcc_linked_program(dir.path());

    let info = elf_requirements(&std::fs::read(&exe).unwrap()).unwrap();
    assert_eq!(info.machine, Machine::Aarch64);
    assert_eq!(info.max_glibc, readelf(&exe).0);
    assert!(info.max_glibc >= Some((2, 34)), "{:?}", info.needs);
    assert!(info.needs.iter().any(|n| n.version == "GLIBC_2.34"), "{:?}", info.needs);
    let err = check_runs_on(&info, "aarch64", JETPACK5_GLIBC).unwrap_err();
    assert!(err.contains("glibc 2.31") && err.contains("JetPack 5") && err.contains("tests/cross-build.sh"), "{err}");
    check_runs_on(&info, "aarch64", JETPACK6_GLIBC).unwrap();

    let ran = Command::new("qemu-aarch64-static").args(["-L", SYSROOT]).arg(&exe).output().expect("qemu runs");
    assert_eq!(stdout(&ran).trim(), "42", "{}", stderr(&ran));
}

#[test]
fn version_under_qemu_is_cargo_tomls() {
    let out = qemu(&["--version"], None);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    assert_eq!(stdout(&out).trim(), format!("pepper-kit {}", cargo_toml_version()));
}

#[test]
fn config_show_under_qemu_matches_this_machines_build() {
    let out = qemu(&["--json", "config", "show"], None);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    let robot = &json_lines(&out)[0];
    let host = &json_lines(&run(&["--json", "config", "show"]))[0];
    let robot = robot.as_object().unwrap();
    assert!(robot.contains_key("detect") && robot.contains_key("ros"), "{robot:?}");
    // The runtime's sections are the same; the technician's [provision] is not in the robot's build.
    assert!(!robot.contains_key("provision"));
    for (key, value) in host.as_object().unwrap() {
        if key != "provision" {
            assert_eq!(robot.get(key), Some(value), "[{key}]");
        }
    }
}

#[test]
fn the_robot_binary_reads_a_technicians_settings_file_and_refuses_typos() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("pepper-kit.toml");
    std::fs::write(
        &file,
        "[detect]\nconf = 0.4\n[provision]\nprefer_binaries = false\n[targets.pepper1]\nhost = \"10.0.0.5\"\n",
    )
    .unwrap();
    let path = file.to_str().unwrap();
    let out = qemu(&["--json", "--config", path, "config", "show"], None);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    let conf = json_lines(&out)[0]["detect"]["conf"].as_f64().unwrap();
    assert!((conf - 0.4).abs() < 1e-6, "{conf}");

    std::fs::write(&file, "[detekt]\nconf = 0.4\n").unwrap();
    let out = qemu(&["--json", "--config", path, "config", "show"], None);
    assert_eq!(code(&out), 2, "{}", stdout(&out));
    assert!(stdout(&out).contains("detekt"), "{}", stdout(&out));
}

#[test]
fn the_robot_binary_has_no_technician_commands() {
    let out = qemu(&["provision", "--host", "x"], None);
    assert_eq!(code(&out), 2);
    assert!(stderr(&out).contains("unrecognized subcommand 'provision'"), "{}", stderr(&out));
}

fn number(v: &Value) -> f64 {
    v.as_f64().expect("a number")
}

#[test]
fn detect_under_qemu_with_aarch64_onnx_runtime_agrees_with_this_machines_build() {
    let image = data("images/bus.jpg");
    let image = image.to_str().unwrap();
    // A small input keeps the emulated run short; both builds get the same.
    let args = ["--json", "detect", "--provider", "cpu", "--imgsz", "320x320", image];
    let host = run(&args);
    assert_eq!(code(&host), 0, "{}", stderr(&host));
    let robot = qemu(&args, Some(&aarch64_ort()));
    assert_eq!(code(&robot), 0, "{}", stderr(&robot));
    let (host, robot) = (&json_lines(&host)[0], &json_lines(&robot)[0]);
    let (hp, rp) = (host["people"].as_array().unwrap(), robot["people"].as_array().unwrap());
    assert!(hp.len() >= 3, "bus.jpg shows people: {host}");
    assert_eq!(rp.len(), hp.len(), "people on the two builds");
    for (r, h) in rp.iter().zip(hp) {
        for i in 0..4 {
            let d = (number(&r["bbox"][i]) - number(&h["bbox"][i])).abs();
            assert!(d <= 2.0, "box coordinate {i} differs by {d} px: {r} vs {h}");
        }
        assert!((number(&r["score"]) - number(&h["score"])).abs() < 0.01, "{r} vs {h}");
    }
}

/// A missing library, and this machine's x86_64 one (what the robot would find in a wrongly
/// copied venv): exit 3 naming it, no panic.
#[test]
fn detect_under_qemu_refuses_a_missing_or_foreign_onnx_runtime() {
    let image = data("images/bus.jpg");
    let missing = root().join("target/aarch64-ort/no-such-libonnxruntime.so");
    let x86 = std::fs::read_dir(root().join(".venv/lib"))
        .unwrap()
        .flatten()
        .map(|d| d.path().join("site-packages/onnxruntime/capi"))
        .find(|d| d.is_dir())
        .expect("the project venv's onnxruntime (tests/setup.sh)");
    let x86 = std::fs::read_dir(x86)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.file_name().unwrap().to_string_lossy().starts_with("libonnxruntime.so."))
        .expect("libonnxruntime.so.* in the venv");
    assert_eq!(elf_requirements(&std::fs::read(&x86).unwrap()).unwrap().machine, Machine::X86_64);
    for lib in [&missing, &x86] {
        let lib = lib.to_str().unwrap();
        let out =
            qemu(&["--json", "detect", "--provider", "cpu", "--onnxruntime-lib", lib, image.to_str().unwrap()], None);
        assert_eq!(code(&out), 3, "{lib}: {}{}", stdout(&out), stderr(&out));
        let error = &json_lines(&out)[0];
        assert!(error["error"].as_str().unwrap().contains(lib), "{error}");
        assert!(error["hint"].is_string(), "{error}");
        assert!(!stderr(&out).contains("panicked"), "{}", stderr(&out));
    }
}
