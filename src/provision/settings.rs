//! `[provision]` of the settings file: where every download comes from (so a lab can mirror
//! them) and the choices of `provision`. Every URL goes into a file on the Jetson or a command,
//! so each is checked: http(s), no whitespace or control characters.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// The provisioning settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProvisionSettings {
    /// The ROS 1 apt repository (Ubuntu 20.04: `deb URL focal main`).
    pub ros_apt: String,
    /// The ROS apt repository's signing key.
    pub ros_key: String,
    /// ros/rosdistro's raw files: rosdep's `rosdep/*.yaml` and `index-v4.yaml` under it.
    pub rosdistro: String,
    /// The focal Noetic image JetPack 6 runs ROS in.
    pub container_image: String,
    /// Mirrors of the pinned git repositories, by the name in provisioning/sources.toml.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub git: BTreeMap<String, String>,
    /// Install the Noetic binaries of the NAOqi packages (arm64, Ubuntu 20.04) instead of
    /// building them from their pinned sources.
    pub prefer_binaries: bool,
    /// Lock the clocks at the power mode's ceiling at boot (`jetson_clocks`); off by default,
    /// since it works against the battery budget.
    pub jetson_clocks: bool,
    /// Install ONNX Runtime with TensorRT (the pinned onnxruntime-gpu wheel) into
    /// /opt/pepper-kit/.venv: the `onnxruntime` step.
    pub onnxruntime: bool,
    /// A pins file replacing provisioning/onnxruntime.toml (a mirror's wheels, with their hashes).
    pub onnxruntime_pins: Option<std::path::PathBuf>,
    /// Build ONNX Runtime on the Jetson from its pinned source with --use_tensorrt
    /// (provisioning/onnxruntime-source.toml) instead of installing the wheel: for JetPack 5,
    /// whose newest wheel is too old. Hours of building; needs CUDA 11.8 or newer.
    pub onnxruntime_from_source: bool,
}

impl Default for ProvisionSettings {
    fn default() -> Self {
        ProvisionSettings {
            ros_apt: "http://packages.ros.org/ros/ubuntu".into(),
            ros_key: "https://raw.githubusercontent.com/ros/rosdistro/master/ros.key".into(),
            rosdistro: "https://raw.githubusercontent.com/ros/rosdistro/master".into(),
            container_image: "ros:noetic-ros-base-focal".into(),
            git: BTreeMap::new(),
            prefer_binaries: true,
            jetson_clocks: false,
            onnxruntime: false,
            onnxruntime_pins: None,
            onnxruntime_from_source: false,
        }
    }
}

/// An http(s) URL with nothing that could break the file or command it goes into.
pub fn check_url(url: &str) -> Result<(), String> {
    let ok = (url.starts_with("https://") || url.starts_with("http://"))
        && url.len() > 8
        && !url.chars().any(|c| c.is_whitespace() || c.is_control() || c == '"' || c == '\'' || c == '\\');
    if ok { Ok(()) } else { Err(format!("{url:?} is not an http(s) URL without spaces or quotes")) }
}

impl ProvisionSettings {
    /// Checks the URLs, the image reference and the mirrors' names.
    pub fn validate(&self) -> Result<(), String> {
        for (key, url) in [("ros_apt", &self.ros_apt), ("ros_key", &self.ros_key), ("rosdistro", &self.rosdistro)] {
            check_url(url).map_err(|e| format!("provision.{key}: {e}"))?;
        }
        let img = &self.container_image;
        if img.is_empty() || !img.chars().all(|c| c.is_ascii_alphanumeric() || "._-/:@".contains(c)) {
            return Err(format!("provision.container_image: {img:?} is not an image reference"));
        }
        let names: Vec<String> = super::sources::all().into_iter().map(|s| s.name).collect();
        for (name, url) in &self.git {
            if !names.contains(name) {
                return Err(format!("provision.git.{name}: no such source (known: {})", names.join(", ")));
            }
            check_url(url).map_err(|e| format!("provision.git.{name}: {e}"))?;
        }
        Ok(())
    }

    /// rosdep's sources list (`/etc/ros/rosdep/sources.list.d/20-default.list`), as `rosdep
    /// init` writes it, from `rosdistro`.
    pub fn rosdep_list(&self) -> String {
        let r = self.rosdistro.trim_end_matches('/');
        format!(
            "# Written by pepper-kit provision (provision.rosdistro of the settings), as `rosdep init` would.\n\
             yaml {r}/rosdep/base.yaml\nyaml {r}/rosdep/python.yaml\nyaml {r}/rosdep/ruby.yaml\n"
        )
    }

    /// rosdep's `ROSDISTRO_INDEX_URL`.
    pub fn rosdistro_index(&self) -> String {
        format!("{}/index-v4.yaml", self.rosdistro.trim_end_matches('/'))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_and_mirrors_are_checked() {
        assert!(ProvisionSettings::default().validate().is_ok());
        let mut s = ProvisionSettings { ros_apt: "http://x/ros main\ndeb http://evil".into(), ..Default::default() };
        assert!(s.validate().unwrap_err().contains("provision.ros_apt"));
        s = ProvisionSettings::default();
        s.git.insert("libqi".into(), "https://lab/libqi.git".into());
        assert!(s.validate().unwrap_err().contains("no such source"));
        s.git.clear();
        s.git.insert("naoqi_libqi".into(), "https://lab.example/libqi.git".into());
        assert!(s.validate().is_ok());
        let s = ProvisionSettings { rosdistro: "https://lab.example/rosdistro/".into(), ..Default::default() };
        assert!(s.rosdep_list().contains("yaml https://lab.example/rosdistro/rosdep/base.yaml\n"));
        assert_eq!(s.rosdistro_index(), "https://lab.example/rosdistro/index-v4.yaml");
    }
}
