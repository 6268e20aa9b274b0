//! The `onnxruntime` provision step on the simulated Jetson: a stand-in onnxruntime-gpu wheel
//! served by the simulated curl, pinned by a pins file override with its real SHA-256; the
//! device's python3 -m venv and pip are the simulators (tests/jetson-sim/bin/python3). And the
//! source build of `provision.onnxruntime_from_source`: ONNX Runtime's pinned tag from the
//! simulated git, its build.sh stand-in and PyPI's hash-pinned cmake (tests/jetson-sim/onnxruntime).

use std::io::Write;

use sha2::{Digest, Sha256};

use super::common::{code, json_lines, root, stderr, stdout};
use super::provision::{provision_bare, status_of};
use super::sshd::Sshd;

const WHEEL: &str = "onnxruntime_gpu-1.22.0-cp310-cp310-linux_aarch64.whl";
const URL: &str = "https://pypi.example.test/jp6/cu126/onnxruntime_gpu-1.22.0-cp310-cp310-linux_aarch64.whl";

/// A wheel-shaped zip with ONNX Runtime's library and TensorRT provider (placeholders).
fn stand_in_wheel() -> Vec<u8> {
    let mut buf = std::io::Cursor::new(Vec::new());
    let mut z = zip::ZipWriter::new(&mut buf);
    let opts = zip::write::SimpleFileOptions::default();
    for name in [
        "onnxruntime/__init__.py",
        "onnxruntime/capi/libonnxruntime.so.1.22.0",
        "onnxruntime/capi/libonnxruntime_providers_tensorrt.so",
        "onnxruntime/capi/libonnxruntime_providers_cuda.so",
    ] {
        z.start_file(name, opts).unwrap();
        z.write_all(b"stand-in\n").unwrap();
    }
    z.finish().unwrap();
    buf.into_inner()
}

fn pins(sha: &str) -> String {
    format!(
        "[r36]\njetpack = \"6\"\npython = \"3.10\"\ncuda = \"12.6\"\ntensorrt = \"10.3\"\npackage = \"onnxruntime-gpu\"\n\
         version = \"1.22.0\"\nwheel = \"{WHEEL}\"\nurl = \"{URL}\"\nsha256 = \"{sha}\"\nsource = \"a stand-in of the test\"\n"
    )
}

#[test]
fn onnxruntime_is_installed_only_from_the_pinned_wheel_then_left_alone() {
    let s = Sshd::jetson();
    s.over_usb();
    let wheel = stand_in_wheel();
    let sha: String = Sha256::digest(&wheel).iter().map(|b| format!("{b:02x}")).collect();
    std::fs::create_dir_all(s.sim_state("served")).unwrap();
    std::fs::write(s.sim_state("served").join(WHEEL), &wheel).unwrap();
    let urls = s.sim_state("data/curl-urls.txt");
    let mut list = std::fs::read_to_string(&urls).unwrap();
    list.push_str(&format!("{URL}\n"));
    std::fs::write(&urls, list).unwrap();
    let config = s.path("pk.toml");
    let pins_file = s.path("pins.toml");
    std::fs::write(
        &config,
        format!("[provision]\nonnxruntime = true\nonnxruntime_pins = \"{}\"\n", pins_file.display()),
    )
    .unwrap();
    let dist = s.path("opt/pepper-kit/.venv/lib/python3.10/site-packages/onnxruntime_gpu-1.22.0.dist-info");
    let run = || provision_bare(&s, &["--config", config.to_str().unwrap()], &[]);

    // Mutation: one digit of the hash changed. The download is refused and deleted, nothing installed.
    let mut wrong = sha.clone().into_bytes();
    wrong[10] = if wrong[10] == b'0' { b'1' } else { b'0' };
    std::fs::write(&pins_file, pins(std::str::from_utf8(&wrong).unwrap())).unwrap();
    let o = run();
    assert_eq!(code(&o), 3, "{}", stdout(&o));
    assert_eq!(status_of(&o, "onnxruntime"), "failed", "{}", stdout(&o));
    let failed = json_lines(&o).into_iter().find(|l| l["step"] == "onnxruntime").unwrap();
    assert!(failed.to_string().contains("computed checksum did NOT match"), "{failed}");
    assert!(!dist.exists(), "installed despite the wrong hash");
    assert!(!s.path(&format!("opt/pepper-kit/provisioning/{WHEEL}")).exists(), "the bad download was kept");
    assert!(!s.sim_state("ort-tensorrt").exists());

    std::fs::write(&pins_file, pins(&sha)).unwrap();
    let o = run();
    assert_eq!(code(&o), 0, "{}\n{}", stdout(&o), stderr(&o));
    assert_eq!(status_of(&o, "onnxruntime"), "changed");
    assert!(dist.is_dir());
    assert!(
        s.path("opt/pepper-kit/.venv/lib/python3.10/site-packages/onnxruntime/capi/libonnxruntime.so.1.22.0").is_file()
    );
    assert!(s.sim_state("ort-tensorrt").exists(), "the TensorRT provider library was installed");
    let calls = std::fs::read_to_string(s.sim_state("calls.log")).unwrap();
    assert!(calls.contains("python3 -m venv /opt/pepper-kit/.venv"), "{calls}");
    assert!(calls.contains("pip install --no-deps --no-index --"), "{calls}");
    let o = run();
    assert_eq!(code(&o), 0, "{}", stdout(&o));
    assert_eq!(status_of(&o, "onnxruntime"), "unchanged");

    // The simulated pip refuses a wheel for another Python, as pip does.
    let mut h = s.root_host();
    let cp38 = "/opt/pepper-kit/onnxruntime_gpu-1.16.3-cp38-cp38-linux_aarch64.whl";
    h.write_root(cp38, &wheel, 0o644, "root", "root").unwrap();
    let r = h.run_root(&["/opt/pepper-kit/.venv/bin/python", "-m", "pip", "install", "--no-deps", cp38]).unwrap();
    assert_eq!(r.status, 1);
    assert!(
        String::from_utf8_lossy(&r.stderr).contains(
            "ERROR: onnxruntime_gpu-1.16.3-cp38-cp38-linux_aarch64.whl is not a supported wheel on this platform."
        ),
        "{}",
        r.tail(3)
    );
}

#[test]
fn the_shipped_jetpack_5_pin_is_refused_before_anything_is_downloaded() {
    let s = Sshd::jetpack(super::sshd::JetPack::Five);
    s.over_usb();
    let config = s.path("pk.toml");
    std::fs::write(&config, "[provision]\nonnxruntime = true\n").unwrap();
    let o = provision_bare(&s, &["--config", config.to_str().unwrap(), "--check"], &[]);
    let failed = json_lines(&o).into_iter().find(|l| l["step"] == "onnxruntime").unwrap();
    assert_eq!(failed["status"], "failed", "{failed}");
    assert!(failed.to_string().contains("older than ONNX Runtime 1.20"), "{failed}");
    let calls = std::fs::read_to_string(s.sim_state("calls.log")).unwrap_or_default();
    assert!(!calls.contains("jetson-ai-lab"), "{calls}");
}

/// JetPack 5 with `provision.onnxruntime_from_source`: the provision of `config`.
fn jetpack_5_from_source() -> (Sshd, std::path::PathBuf) {
    let s = Sshd::jetpack(super::sshd::JetPack::Five);
    s.over_usb();
    let config = s.path("pk.toml");
    std::fs::write(&config, "[provision]\nonnxruntime_from_source = true\n").unwrap();
    (s, config)
}

fn calls(s: &Sshd) -> String {
    std::fs::read_to_string(s.sim_state("calls.log")).unwrap_or_default()
}

#[test]
fn onnxruntime_is_built_from_its_pinned_source_once_jetpack_5_has_cuda_11_8() {
    let (s, config) = jetpack_5_from_source();
    let run = || provision_bare(&s, &["--config", config.to_str().unwrap()], &[]);
    // JetPack 5 as flashed: CUDA 11.4 (with nvidia-jetpack), below ONNX Runtime's 11.8. Refused,
    // saying what to install, before anything is cloned.
    let o = run();
    assert_eq!(code(&o), 3, "{}", stdout(&o));
    let failed = json_lines(&o).into_iter().find(|l| l["step"] == "onnxruntime").unwrap();
    assert_eq!(failed["status"], "failed", "{failed}");
    let text = failed.to_string();
    assert!(
        text.contains("needs CUDA 11.8 or newer; this Jetson has 11.4") && text.contains("cuda-compat-11-8"),
        "{text}"
    );
    assert!(!calls(&s).contains("onnxruntime.git"), "{}", calls(&s));

    // NVIDIA's CUDA 11.8 for Jetson, with its compat libraries, installed by the technician.
    let mut pk = std::fs::read_to_string(s.sim_state("packages")).unwrap();
    pk.push_str("cuda-nvcc-11-8 11.8.89-1\ncuda-compat-11-8 11.8.31339915-1\n");
    std::fs::write(s.sim_state("packages"), pk).unwrap();
    let o = run();
    assert_eq!(code(&o), 0, "{}\n{}", stdout(&o), stderr(&o));
    let step = json_lines(&o).into_iter().find(|l| l["step"] == "onnxruntime").unwrap();
    assert_eq!(step["status"], "changed", "{step}");
    assert_eq!(step["expected_minutes"], 240, "{step}");
    let c = calls(&s);
    for want in [
        "git clone --filter=blob:none --branch v1.20.0 https://github.com/microsoft/onnxruntime.git onnxruntime",
        "git -C onnxruntime checkout --detach c4fb724e810bb496165b9015c77f402727392933",
        "-m pip install --require-hashes --no-deps -r /opt/pepper-kit/provisioning/onnxruntime-cmake.txt",
        "--use_tensorrt --cuda_home /usr/local/cuda-11.8",
        "apt-get install -y --no-install-recommends",
    ] {
        assert!(c.contains(want), "no {want:?} in\n{c}");
    }
    assert!(c.lines().any(|l| l.starts_with("apt-get install") && l.contains(" g++-10")), "{c}");
    let site = s.path("opt/pepper-kit/.venv/lib/python3.8/site-packages");
    assert!(site.join("onnxruntime_gpu-1.20.0.dist-info").is_dir());
    assert!(site.join("onnxruntime/capi/libonnxruntime.so.1.20.0").is_file());
    assert!(s.sim_state("ort-tensorrt").exists(), "the TensorRT provider library was installed");
    // The runtime's unit is pointed at CUDA 11.8's compat libraries.
    let env = std::fs::read_to_string(s.path("etc/pepper-kit/cuda.env")).unwrap();
    assert!(env.contains("LD_LIBRARY_PATH=/usr/local/cuda-11.8/compat"), "{env}");
    let unit = std::fs::read_to_string(s.path("etc/systemd/system/pepper-kit.service")).unwrap();
    assert!(unit.contains("EnvironmentFile=-/etc/pepper-kit/cuda.env"), "{unit}");

    // Built once: the rerun checks the stamp and the wheel, and builds nothing.
    let before = calls(&s).len();
    let o = run();
    assert_eq!(code(&o), 0, "{}", stdout(&o));
    assert_eq!(status_of(&o, "onnxruntime"), "unchanged");
    assert!(!calls(&s)[before..].contains("build.sh"), "{}", &calls(&s)[before..]);
}

#[test]
fn the_source_build_script_fails_where_the_real_build_would() {
    let (s, config) = jetpack_5_from_source();
    let mut pk = std::fs::read_to_string(s.sim_state("packages")).unwrap();
    pk.push_str("cuda-nvcc-11-8 11.8.89-1\ncuda-compat-11-8 11.8.31339915-1\n");
    std::fs::write(s.sim_state("packages"), pk).unwrap();
    let o = provision_bare(&s, &["--config", config.to_str().unwrap()], &[]);
    assert_eq!(code(&o), 0, "{}", stdout(&o));
    let script = std::fs::read_to_string(root().join("provisioning/scripts/build-onnxruntime.sh")).unwrap();
    let src = pepper_kit::provision::onnxruntime::source_pin();
    let mut h = s.root_host();
    let rerun_with = |h: &mut pepper_kit::remote::sudo::Host, text: &str, cmake: &str, gcc: &str| {
        h.write_root("/opt/pepper-kit/provisioning/mutated.sh", text.as_bytes(), 0o755, "root", "root").unwrap();
        h.write_root("/opt/pepper-kit/provisioning/onnxruntime-cmake.txt", cmake.as_bytes(), 0o644, "root", "root")
            .unwrap();
        let r = h
            .run_root(&[
                "bash",
                "/opt/pepper-kit/provisioning/mutated.sh",
                &src.url,
                &src.git_ref,
                &src.commit,
                &src.version,
                "/usr/local/cuda-11.8",
                gcc,
            ])
            .unwrap();
        (r.status, format!("{}{}", r.stdout_str(), String::from_utf8_lossy(&r.stderr)))
    };
    let gcc = src.min_gcc.to_string();
    let rerun = |h: &mut pepper_kit::remote::sudo::Host, text: &str, cmake: &str| rerun_with(h, text, cmake, &gcc);
    let good_cmake = format!("{}\n", src.cmake_requirement);
    // The shipped script, run again by hand: it succeeds (the checkout is kept).
    let (status, out) = rerun(&mut h, &script, &good_cmake);
    assert_eq!(status, 0, "{out}");
    // One digit of cmake's hash changed: pip refuses the download.
    let bad = good_cmake.replace("795c4c7f", "795c4c7e");
    let (status, out) = rerun(&mut h, &script, &bad);
    assert_ne!(status, 0);
    assert!(out.contains("DO NOT MATCH THE HASHES"), "{out}");
    // Each of these mutations of the script fails the build, as the real one would.
    for (from, to, says) in [
        (" --allow_running_as_root", "", "Running as root is not allowed"),
        ("export PATH=\"$work/cmake-venv/bin:", "export PATH=\"", "You are running version 3.16.3"),
        ("export CC=\"gcc-$gcc\" CXX=\"g++-$gcc\" CUDAHOSTCXX=\"g++-$gcc\"", "true", "GCC>9.4 is required"),
        ("CMAKE_CUDA_ARCHITECTURES=87 ", "", "sm_87"),
    ] {
        assert!(script.contains(from), "{from:?}");
        let (status, out) = rerun(&mut h, &script.replace(from, to), &good_cmake);
        assert_ne!(status, 0, "{from:?} removed still builds: {out}");
        assert!(out.contains(says), "{from:?}: {out}");
    }
    // The GCC the script is given is the one it builds with: Ubuntu 20.04's own 9 fails.
    let (status, out) = rerun_with(&mut h, &script, &good_cmake, "9");
    assert_ne!(status, 0, "{out}");
    assert!(out.contains("CXX=g++-9") && out.contains("GCC>9.4 is required"), "{out}");
}
