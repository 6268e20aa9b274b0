//! What a deploy installs: the files of one release with their SHA-256, in the device layout's
//! relative paths (`bin/pepper-kit`, `share/...`). The release is named `<version>-<hash8>`,
//! `hash` being the SHA-256 of the bundle's manifest (a `sha256sum` listing, sorted), so the same
//! files always make the same release and a changed byte a new one. Pure but for reading the
//! local files in [`assemble`].

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::config::Settings;
use crate::error::{Error, Result};
use crate::flash::image::hex;

/// The runtime's unit, shipped in every bundle (`share/systemd/`) and installed by deploy when
/// the device's differs.
pub const UNIT: &str = include_str!("../../provisioning/systemd/pepper-kit.service");

/// The binary's path in a release.
pub const BINARY: &str = "bin/pepper-kit";
/// The settings' path in a release (the unit's `--config`).
pub const SETTINGS: &str = "share/pepper-kit.toml";
/// The unit's path in a release.
pub const UNIT_FILE: &str = "share/systemd/pepper-kit.service";

/// One file of a release.
#[derive(Clone, Debug)]
pub struct BundleFile {
    /// Relative to the release folder.
    pub rel: String,
    pub data: Vec<u8>,
    pub mode: u32,
    pub sha256: String,
}

impl BundleFile {
    pub fn new(rel: &str, data: Vec<u8>, mode: u32) -> Self {
        BundleFile { rel: rel.to_string(), sha256: hex(&Sha256::digest(&data)), data, mode }
    }
}

/// The files of one release.
#[derive(Clone, Debug)]
pub struct Bundle {
    pub files: Vec<BundleFile>,
    /// When the binary was built (its modification time), Unix seconds.
    pub built_unix: f64,
}

/// `release.json` of a release folder (the shared format).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReleaseInfo {
    pub version: String,
    /// The SHA-256 of the bundle's manifest.
    pub hash: String,
    pub sha256_binary: String,
    pub built_unix: f64,
    pub deployed_unix: f64,
}

impl Bundle {
    /// The `sha256sum` listing of the files (`HEX  PATH` lines, sorted by path), with each path
    /// under `prefix` (`""` for the relative manifest the hash is taken of).
    pub fn manifest(&self, prefix: &str) -> String {
        let mut files: Vec<&BundleFile> = self.files.iter().collect();
        files.sort_by(|a, b| a.rel.cmp(&b.rel));
        files.iter().map(|f| format!("{}  {prefix}{}\n", f.sha256, f.rel)).collect()
    }

    /// The release's content hash: SHA-256 of the relative manifest.
    pub fn hash(&self) -> String {
        hex(&Sha256::digest(self.manifest("").as_bytes()))
    }

    /// Bytes of all the files.
    pub fn size(&self) -> u64 {
        self.files.iter().map(|f| f.data.len() as u64).sum()
    }

    pub fn file(&self, rel: &str) -> Option<&BundleFile> {
        self.files.iter().find(|f| f.rel == rel)
    }

    /// The binary (always present: [`assemble`] puts it first).
    pub fn binary(&self) -> &BundleFile {
        self.file(BINARY).expect("a bundle holds the binary")
    }

    /// The release.json of this bundle deployed at `deployed_unix` as `version`.
    pub fn info(&self, version: &str, deployed_unix: f64) -> ReleaseInfo {
        ReleaseInfo {
            version: version.to_string(),
            hash: self.hash(),
            sha256_binary: self.binary().sha256.clone(),
            built_unix: self.built_unix,
            deployed_unix,
        }
    }
}

/// `<version>-<first 8 hex digits of the hash>`.
pub fn release_name(version: &str, hash: &str) -> String {
    format!("{version}-{}", &hash[..8.min(hash.len())])
}

/// The version in `pepper-kit --version` output (`pepper-kit 0.1.0`).
pub fn parse_version(output: &str) -> Option<String> {
    let v = output.split_whitespace().nth(1)?;
    v.chars().all(|c| c.is_ascii_alphanumeric() || ".-+_".contains(c)).then(|| v.to_string())
}

/// The local files a bundle is made of.
#[derive(Clone, Debug)]
pub struct Sources {
    pub binary: PathBuf,
    pub model: PathBuf,
    /// The runtime settings shipped (their `detect.model` is pointed at the shipped model).
    pub settings: Settings,
    /// Camera extrinsics to ship (`share/extrinsics.yaml`, named by the shipped settings).
    pub extrinsics: Option<PathBuf>,
}

fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// Reads the local files into a bundle.
pub fn assemble(src: &Sources) -> Result<Bundle> {
    let binary = read(&src.binary)?;
    let built_unix = std::fs::metadata(&src.binary)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0.0, |d| d.as_secs_f64());
    let model_name = src
        .model
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".onnx") && !n.starts_with('.'))
        .ok_or_else(|| {
            Error::input(&src.model, "not a .onnx model file").with_hint("give the pose model with --model")
        })?;
    let model = read(&src.model)?;
    let mut settings = src.settings.clone();
    // Relative to the binary's release folder (config::resolve_data_path), so each release
    // runs its own model, also after a rollback.
    settings.detect.model = PathBuf::from("share").join(&model_name);
    let mut files = vec![BundleFile::new(BINARY, binary, 0o755)];
    if let Some(x) = &src.extrinsics {
        files.push(BundleFile::new("share/extrinsics.yaml", read(x)?, 0o644));
        settings.ros.extrinsics = Some(PathBuf::from(super::layout::CURRENT).join("share/extrinsics.yaml"));
    }
    files.push(BundleFile::new(&format!("share/{model_name}"), model, 0o644));
    files.push(BundleFile::new(SETTINGS, settings.to_toml().into_bytes(), 0o644));
    files.push(BundleFile::new(UNIT_FILE, UNIT.as_bytes().to_vec(), 0o644));
    Ok(Bundle { files, built_unix })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bundle(binary: &[u8]) -> Bundle {
        Bundle {
            files: vec![
                BundleFile::new("share/m.onnx", b"model".to_vec(), 0o644),
                BundleFile::new(BINARY, binary.to_vec(), 0o755),
            ],
            built_unix: 1.0,
        }
    }

    #[test]
    fn the_manifest_is_a_sorted_sha256sum_listing() {
        let b = bundle(b"abc");
        // SHA-256("abc") from FIPS 180-2's example; SHA-256("model") by `printf model | sha256sum`.
        let abc = "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad";
        let model = "9372c470eeadd5ecd9c3c74c2b3cb633f8e2f2fad799250a0f70d652b6b825e4";
        assert_eq!(b.manifest(""), format!("{abc}  bin/pepper-kit\n{model}  share/m.onnx\n"));
        assert_eq!(b.manifest("/x/"), format!("{abc}  /x/bin/pepper-kit\n{model}  /x/share/m.onnx\n"));
        assert_eq!(b.size(), 8);
        let info = b.info("0.1.0", 2.0);
        assert_eq!(info.sha256_binary, abc);
        assert_eq!(release_name("0.1.0", &info.hash), format!("0.1.0-{}", &info.hash[..8]));
    }

    #[test]
    fn one_changed_byte_is_another_release() {
        assert_eq!(bundle(b"abc").hash(), bundle(b"abc").hash());
        assert_ne!(bundle(b"abc").hash(), bundle(b"abd").hash());
    }

    #[test]
    fn versions_are_read_from_the_binary_s_own_words() {
        assert_eq!(parse_version("pepper-kit 0.1.0\n").as_deref(), Some("0.1.0"));
        assert_eq!(parse_version("pepper-kit 0.1.0/../x").as_deref(), None, "no path in a folder name");
        assert_eq!(parse_version("garbage").as_deref(), None);
    }
}
