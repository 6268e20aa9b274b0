//! The cache key of a TensorRT engine set and its metadata file, `engine.json` (the shared
//! device layout: `/opt/pepper-kit/engines/<key16>/engine.json`).
//!
//! An engine only runs on the GPU and TensorRT version that built it, and it is only the same
//! engine for the same model, precision and input shape: the key is the SHA-256 of the
//! canonical JSON (keys sorted, no spaces) of `{model_sha256, tensorrt, l4t, gpu, precision,
//! input}`, and the folder is named by its first 16 hex digits.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::flash::image::hex;

pub use crate::config::Precision;

/// Everything an engine depends on.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct KeyInputs {
    pub model_sha256: String,
    /// `10.3.0`: the TensorRT release (major.minor.patch).
    pub tensorrt: String,
    /// `36.4.3`.
    pub l4t: String,
    /// `Orin (nvgpu)`.
    pub gpu: String,
    pub precision: Precision,
    /// `[width, height]` of the network input.
    pub input: [u32; 2],
}

impl KeyInputs {
    /// The canonical JSON the key hashes: object keys sorted, compact.
    pub fn canonical_json(&self) -> String {
        // serde_json's `Value` keeps objects in a BTreeMap (no `preserve_order`): sorted keys.
        let v = serde_json::to_value(self).expect("key inputs serialise");
        serde_json::to_string(&v).expect("a value serialises")
    }

    /// The 64-hex-digit key.
    pub fn key(&self) -> String {
        hex(&Sha256::digest(self.canonical_json().as_bytes()))
    }
}

/// The folder name of an engine set: the key's first 16 hex digits.
pub fn key16(key: &str) -> &str {
    &key[..16.min(key.len())]
}

/// Latency figures of trtexec's summary, in ms; `None` where the version does not print one.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    pub min: Option<f64>,
    pub mean: Option<f64>,
    pub median: Option<f64>,
    pub p90: Option<f64>,
    pub p95: Option<f64>,
    pub p99: Option<f64>,
}

/// trtexec's figures as `engine.json` keeps them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrtexecFigures {
    pub throughput_qps: f64,
    pub latency_ms: Stats,
    pub gpu_compute_ms: Stats,
}

/// `engine.json`, the shared format: the key, the inputs it hashes (top-level fields), and
/// how the engine was built and measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EngineJson {
    pub key: String,
    #[serde(flatten)]
    pub inputs: KeyInputs,
    pub workspace_mib: u64,
    pub built_unix: f64,
    pub trtexec: TrtexecFigures,
    pub drift: super::drift::DriftReport,
    /// The nvpmodel mode trtexec timed the engine in (absent in files of older builds).
    #[serde(default)]
    pub power_mode: Option<String>,
}

impl EngineJson {
    /// True when the file describes an engine of exactly `inputs` (its key recomputed, not trusted).
    pub fn matches(&self, inputs: &KeyInputs) -> bool {
        self.inputs == *inputs && self.key == inputs.key()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs() -> KeyInputs {
        KeyInputs {
            model_sha256: "ab".repeat(32),
            tensorrt: "10.3.0".into(),
            l4t: "36.4.3".into(),
            gpu: "Orin (nvgpu)".into(),
            precision: Precision::Fp16,
            input: [640, 384],
        }
    }

    #[test]
    fn the_key_hashes_the_sorted_compact_json() {
        // Written by hand, keys in byte order: the truth does not come from serde.
        let by_hand = format!(
            "{{\"gpu\":\"Orin (nvgpu)\",\"input\":[640,384],\"l4t\":\"36.4.3\",\"model_sha256\":\"{}\",\"precision\":\"fp16\",\"tensorrt\":\"10.3.0\"}}",
            "ab".repeat(32)
        );
        assert_eq!(inputs().canonical_json(), by_hand);
        assert_eq!(inputs().key(), hex(&Sha256::digest(by_hand.as_bytes())));
        assert_eq!(inputs().key().len(), 64);
        assert_eq!(key16(&inputs().key()).len(), 16);
    }

    #[test]
    fn engine_json_keeps_the_inputs_at_the_top_and_is_checked_against_its_key() {
        let e = EngineJson {
            key: inputs().key(),
            inputs: inputs(),
            workspace_mib: 2048,
            built_unix: 1.0,
            trtexec: TrtexecFigures::default(),
            drift: Default::default(),
            power_mode: Some("7W".into()),
        };
        let v = serde_json::to_value(&e).unwrap();
        assert_eq!((v["tensorrt"].as_str(), v["precision"].as_str()), (Some("10.3.0"), Some("fp16")));
        assert_eq!(v["trtexec"]["latency_ms"]["p90"], serde_json::Value::Null);
        assert!(e.matches(&inputs()));
        // Mutation: a file whose key was not made from its inputs is not trusted.
        assert!(!EngineJson { key: "0".repeat(64), ..e.clone() }.matches(&inputs()));
        assert!(!e.matches(&KeyInputs { l4t: "36.4.4".into(), ..inputs() }));
    }

    #[test]
    fn every_input_changes_the_key() {
        let base = inputs().key();
        let mutants: Vec<KeyInputs> = vec![
            KeyInputs { model_sha256: "cd".repeat(32), ..inputs() },
            KeyInputs { tensorrt: "8.5.2".into(), ..inputs() },
            KeyInputs { l4t: "36.4.4".into(), ..inputs() },
            KeyInputs { gpu: "Xavier".into(), ..inputs() },
            KeyInputs { precision: Precision::Int8, ..inputs() },
            KeyInputs { input: [640, 640], ..inputs() },
        ];
        for m in mutants {
            assert_ne!(m.key(), base, "{m:?}");
        }
    }
}
