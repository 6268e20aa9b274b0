//! trtexec (`/usr/src/tensorrt/bin/trtexec`): the flags each TensorRT version accepts, and its
//! performance summary read back. Pure functions, tested on real published logs.
//!
//! Flags (NVIDIA's trtexec documentation of each release): the workspace is
//! `--memPoolSize=workspace:N` (MiB) since TensorRT 8.4, which deprecated `--workspace=N`;
//! TensorRT 10 removed `--workspace` (and `--explicitBatch`, implicit for ONNX since 8.x), so it
//! is only given to a TensorRT older than 8.4. The timing cache `--timingCacheFile` exists on
//! 8.x and 10.x alike. A dynamic input gets one profile: min = opt = max = the runtime's shape.
//!
//! Summary: TensorRT 8.5 and 10.x print `percentile(90%)`, `percentile(95%)` and
//! `percentile(99%)`; TensorRT 8.4 and older only `percentile(99%)`: a figure a version does not
//! print is `None`, never 0.

use super::key::{Stats, TrtexecFigures};

/// A TensorRT release.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct TrtVersion {
    pub major: u32,
    pub minor: u32,
    pub patch: u32,
}

impl TrtVersion {
    /// From a Debian package version (`10.3.0.30-1+cuda12.5`, `8.5.2.2-1+cuda11.4`) or `10.3.0`.
    pub fn parse(text: &str) -> Option<TrtVersion> {
        let mut it = text.trim().split(['.', '-', '+']).map(|p| p.parse::<u32>());
        let major = it.next()?.ok()?;
        let minor = it.next()?.ok()?;
        let patch = it.next().and_then(|p| p.ok()).unwrap_or(0);
        Some(TrtVersion { major, minor, patch })
    }

    /// From trtexec's banner, `[TensorRT v100300]` (10.3.0) or `[TensorRT v8502]` (8.5.2).
    pub fn from_banner(log: &str) -> Option<TrtVersion> {
        let at = log.find("[TensorRT v")? + "[TensorRT v".len();
        let digits: String = log[at..].chars().take_while(|c| c.is_ascii_digit()).collect();
        let n: u32 = digits.parse().ok()?;
        // v8502: 8.5.0.2 (major*1000 + minor*100 + patch); v100300: 10.3.0.0 (major*10000 + minor*100 + patch).
        Some(if n >= 100_000 {
            TrtVersion { major: n / 10_000, minor: n / 100 % 100, patch: n % 100 }
        } else {
            TrtVersion { major: n / 1000, minor: n / 100 % 10, patch: n % 100 }
        })
    }

    fn at_least(&self, major: u32, minor: u32) -> bool {
        (self.major, self.minor) >= (major, minor)
    }
}

impl std::fmt::Display for TrtVersion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}.{}", self.major, self.minor, self.patch)
    }
}

/// What one trtexec build-and-measure run is asked for.
#[derive(Clone, Debug)]
pub struct BuildRequest {
    pub onnx: String,
    pub engine: String,
    pub timing_cache: String,
    pub int8: bool,
    pub calib: Option<String>,
    pub workspace_mib: u64,
    /// The input's name and `[width, height]` when the model's input is dynamic.
    pub dynamic_input: Option<(String, [u32; 2])>,
}

/// trtexec's argument list (without the program) for `version`.
pub fn argv(version: TrtVersion, r: &BuildRequest) -> Vec<String> {
    let mut v = vec![format!("--onnx={}", r.onnx), format!("--saveEngine={}", r.engine)];
    // FP16 kernels are always allowed: INT8 layers fall back to FP16, not FP32, where INT8 has none.
    v.push("--fp16".into());
    if r.int8 {
        v.push("--int8".into());
        if let Some(c) = &r.calib {
            v.push(format!("--calib={c}"));
        }
    }
    if version.at_least(8, 4) {
        v.push(format!("--memPoolSize=workspace:{}", r.workspace_mib));
    } else {
        v.push(format!("--workspace={}", r.workspace_mib));
        v.push("--explicitBatch".into());
    }
    v.push(format!("--timingCacheFile={}", r.timing_cache));
    if let Some((name, [w, h])) = &r.dynamic_input {
        let shape = format!("{name}:1x3x{h}x{w}");
        for flag in ["--minShapes", "--optShapes", "--maxShapes"] {
            v.push(format!("{flag}={shape}"));
        }
    }
    v
}

/// True when a failed build ran out of memory (TensorRT's and CUDA's own messages).
pub fn out_of_memory(log: &str) -> bool {
    [
        "Requested amount of GPU memory",
        "out of memory",
        "Error Code 2: OutOfMemory",
        "cudaErrorMemoryAllocation",
        "std::bad_alloc",
    ]
    .iter()
    .any(|m| log.contains(m))
}

/// The `=== Performance summary ===` of a trtexec log; `None` without a summary or throughput.
pub fn parse_summary(log: &str) -> Option<TrtexecFigures> {
    let at = log.find("=== Performance summary ===")?;
    let summary = &log[at..];
    let field = |prefix: &str| -> Option<&str> {
        summary.lines().find_map(|l| {
            let body = l.split("] ").last().unwrap_or(l);
            body.strip_prefix(prefix)
        })
    };
    let throughput = field("Throughput: ")?.split_whitespace().next()?.parse().ok()?;
    Some(TrtexecFigures {
        throughput_qps: throughput,
        latency_ms: field("Latency: ").map(parse_stats).unwrap_or_default(),
        gpu_compute_ms: field("GPU Compute Time: ").map(parse_stats).unwrap_or_default(),
    })
}

/// `min = 30.1 ms, max = 30.8 ms, mean = ..., median = ..., percentile(90%) = ... ms, ...`.
fn parse_stats(text: &str) -> Stats {
    let mut s = Stats::default();
    for part in text.split(", ") {
        let Some((name, value)) = part.split_once(" = ") else { continue };
        let Some(value) = value.trim().strip_suffix("ms").and_then(|v| v.trim().parse::<f64>().ok()) else {
            continue;
        };
        let slot = match name.trim() {
            "min" => &mut s.min,
            "mean" => &mut s.mean,
            "median" => &mut s.median,
            "percentile(90%)" => &mut s.p90,
            "percentile(95%)" => &mut s.p95,
            "percentile(99%)" => &mut s.p99,
            _ => continue,
        };
        *slot = Some(value);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// TensorRT 10 on a desktop GPU (ptlflow issue #65, 2024-05-27; also in hardware-facts.md).
    const TRT10: &str = "[05/27/2024-16:38:42] [I] === Performance summary ===
[05/27/2024-16:38:42] [I] Throughput: 32.7261 qps
[05/27/2024-16:38:42] [I] Latency: min = 30.1348 ms, max = 30.887 ms, mean = 30.7571 ms, median = 30.7585 ms, percentile(90%) = 30.8303 ms, percentile(95%) = 30.8396 ms, percentile(99%) = 30.8523 ms
[05/27/2024-16:38:42] [I] Enqueue Time: min = 29.4951 ms, max = 31.1035 ms, mean = 30.2854 ms, median = 30.2815 ms, percentile(90%) = 30.5007 ms, percentile(95%) = 30.7004 ms, percentile(99%) = 31.0061 ms
[05/27/2024-16:38:42] [I] GPU Compute Time: min = 29.8193 ms, max = 30.4572 ms, mean = 30.3322 ms, median = 30.333 ms, percentile(90%) = 30.4037 ms, percentile(95%) = 30.4156 ms, percentile(99%) = 30.4204 ms
[05/27/2024-16:38:42] [I] Total Host Walltime: 3.08622 s
";

    /// TensorRT 8.4 on a Jetson AGX Xavier (OE4T/meta-tegra pull request #952): 99% only.
    const TRT84: &str = "[03/11/2022-14:57:03] [I] === Performance summary ===
[03/11/2022-14:57:03] [I] Throughput: 41087.7 qps
[03/11/2022-14:57:03] [I] Latency: min = 0.387207 ms, max = 0.447357 ms, mean = 0.402238 ms, median = 0.401947 ms, percentile(99%) = 0.420288 ms
[03/11/2022-14:57:03] [I] Enqueue Time: min = 0.0830078 ms, max = 0.229004 ms, mean = 0.090497 ms, median = 0.0871582 ms, percentile(99%) = 0.126099 ms
[03/11/2022-14:57:03] [I] GPU Compute Time: min = 0.375977 ms, max = 0.403564 ms, mean = 0.388221 ms, median = 0.388443 ms, percentile(99%) = 0.393188 ms
[03/11/2022-14:57:03] [I] Total Host Walltime: 3.00119 s
&&&& PASSED TensorRT.trtexec [TensorRT v8400] # trtexec --loadEngine=mnist16.trt --batch=16
";

    #[test]
    fn a_tensorrt_10_summary_has_every_percentile() {
        let f = parse_summary(TRT10).unwrap();
        assert_eq!(f.throughput_qps, 32.7261);
        let l = &f.latency_ms;
        assert_eq!(
            (l.min, l.mean, l.median, l.p90, l.p95, l.p99),
            (Some(30.1348), Some(30.7571), Some(30.7585), Some(30.8303), Some(30.8396), Some(30.8523))
        );
        assert_eq!(f.gpu_compute_ms.mean, Some(30.3322));
        assert_eq!(f.gpu_compute_ms.p95, Some(30.4156));
    }

    #[test]
    fn percentiles_an_older_tensorrt_does_not_print_are_missing_not_zero() {
        let f = parse_summary(TRT84).unwrap();
        assert_eq!(f.throughput_qps, 41087.7);
        assert_eq!(f.latency_ms.p99, Some(0.420288));
        assert_eq!((f.latency_ms.p90, f.latency_ms.p95), (None, None));
        assert_eq!((f.gpu_compute_ms.p90, f.gpu_compute_ms.median), (None, Some(0.388443)));
        // Mutation: the Throughput line removed, no figures at all (not a zero throughput).
        let cut: String = TRT84.lines().filter(|l| !l.contains("Throughput")).map(|l| format!("{l}\n")).collect();
        assert_eq!(parse_summary(&cut), None);
        assert_eq!(parse_summary("[I] Engine built.\n"), None);
    }

    #[test]
    fn versions_from_packages_and_banners() {
        let v10 = TrtVersion { major: 10, minor: 3, patch: 0 };
        assert_eq!(TrtVersion::parse("10.3.0.30-1+cuda12.5"), Some(v10));
        assert_eq!(TrtVersion::parse("8.5.2.2-1+cuda11.4"), Some(TrtVersion { major: 8, minor: 5, patch: 2 }));
        assert_eq!(TrtVersion::from_banner("&&&& RUNNING TensorRT.trtexec [TensorRT v100300] # x"), Some(v10));
        assert_eq!(TrtVersion::from_banner("[TensorRT v8502] #"), Some(TrtVersion { major: 8, minor: 5, patch: 2 }));
        assert_eq!(TrtVersion::from_banner("[TensorRT v8400]"), Some(TrtVersion { major: 8, minor: 4, patch: 0 }));
        assert_eq!(TrtVersion::parse("garbage"), None);
    }

    #[test]
    fn the_workspace_flag_follows_the_version() {
        let r = BuildRequest {
            onnx: "m.onnx".into(),
            engine: "m.engine".into(),
            timing_cache: "t.cache".into(),
            int8: false,
            calib: None,
            workspace_mib: 2048,
            dynamic_input: Some(("images".into(), [640, 384])),
        };
        let v10 = argv(TrtVersion { major: 10, minor: 3, patch: 0 }, &r);
        assert!(v10.contains(&"--memPoolSize=workspace:2048".to_string()));
        assert!(!v10.iter().any(|a| a.starts_with("--workspace") || a == "--explicitBatch"));
        assert!(v10.contains(&"--optShapes=images:1x3x384x640".to_string()));
        let v85 = argv(TrtVersion { major: 8, minor: 5, patch: 2 }, &r);
        assert!(v85.contains(&"--memPoolSize=workspace:2048".to_string()));
        let v82 = argv(TrtVersion { major: 8, minor: 2, patch: 1 }, &r);
        assert!(v82.contains(&"--workspace=2048".to_string()) && !v82.iter().any(|a| a.starts_with("--memPool")));
        let int8 = argv(
            TrtVersion { major: 10, minor: 3, patch: 0 },
            &BuildRequest { int8: true, calib: Some("c".into()), ..r },
        );
        assert!(int8.contains(&"--int8".to_string()) && int8.contains(&"--calib=c".to_string()));
    }

    #[test]
    fn out_of_memory_is_recognised() {
        assert!(out_of_memory(
            "[W] [TRT] Requested amount of GPU memory (2242164096 bytes) could not be allocated. There may not be enough free memory for allocation to succeed."
        ));
        assert!(!out_of_memory("[E] Unknown option: --workspace 2048"));
    }
}
