//! ROS graph names as every ROS 1 node takes them (<https://wiki.ros.org/Names>): the node's
//! name and namespace (`__name:=`, `__ns:=`, `ROS_NAMESPACE`), special keys (`__master:=`,
//! `__ip:=`, `__hostname:=`, `__log:=`), topic remapping (`from:=to`), and the resolution of
//! relative (`camera/color`), private (`~markers`) and global (`/tf`) names.
//!
//! Remappings are resolved when they are read, as rospy and roscpp do: both sides are
//! resolved against the node's namespace (a private source against the node name), and a
//! name is looked up after it is resolved.

use crate::error::{Error, Result};

/// The node's names and the command line's remappings.
#[derive(Clone, Debug, PartialEq)]
pub struct RosNames {
    /// The node's namespace, `/` or `/a/b` (no trailing slash).
    pub namespace: String,
    /// The node's fully resolved name, `/a/b/pepper_kit`.
    pub node: String,
    /// `__master:=URI`, which wins over `ROS_MASTER_URI`.
    pub master_uri: Option<String>,
    /// `__ip:=` / `__hostname:=`, which win over `ROS_IP` / `ROS_HOSTNAME`.
    pub ip: Option<String>,
    pub hostname: Option<String>,
    remaps: Vec<(String, String)>,
}

/// The ROS master's URI: `given` (`__master:=`, `--master`), else `ROS_MASTER_URI`, else the
/// local default; it must be an `http://` URI.
pub fn master_uri(given: Option<&str>) -> Result<String> {
    let uri = given
        .map(str::to_string)
        .or_else(|| std::env::var("ROS_MASTER_URI").ok())
        .unwrap_or_else(|| "http://localhost:11311".to_string());
    if !uri.starts_with("http://") {
        return Err(Error::usage(format!("ROS master URI '{uri}' is not an http:// URI"))
            .with_hint("set ROS_MASTER_URI=http://HOST:11311 (or __master:=, or calibrate's --master)"));
    }
    Ok(uri)
}

/// Whether `name` is a legal ROS graph name: letters, digits, `_` and `/`, starting with a
/// letter, `/` or `~`, with no empty component.
pub fn is_legal(name: &str) -> bool {
    let mut chars = name.chars();
    let Some(first) = chars.next() else { return false };
    if !(first.is_ascii_alphabetic() || first == '/' || first == '~') {
        return false;
    }
    name.chars().skip(1).all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/') && !name[1..].contains("//")
}

fn join(ns: &str, name: &str) -> String {
    let name = name.trim_end_matches('/');
    if ns == "/" { format!("/{name}") } else { format!("{ns}/{name}") }
}

fn canonical_ns(ns: &str) -> String {
    let trimmed = ns.trim_matches('/');
    if trimmed.is_empty() { "/".to_string() } else { format!("/{trimmed}") }
}

impl RosNames {
    /// Reads the ROS arguments (`key:=value`) of a command line. `namespace_env` is
    /// `ROS_NAMESPACE`; `default_name` the node's name when `__name:=` is not given.
    pub fn from_args(args: &[String], namespace_env: Option<&str>, default_name: &str) -> Result<Self> {
        let bad = |arg: &str, why: &str| {
            Error::usage(format!("ROS argument '{arg}': {why}"))
                .with_hint("ROS arguments are `from:=to` remappings and `__name:=`, `__ns:=`, `__master:=`, `__ip:=`, `__hostname:=`")
        };
        let mut name = default_name.to_string();
        let mut namespace = canonical_ns(namespace_env.unwrap_or("/"));
        let (mut master_uri, mut ip, mut hostname) = (None, None, None);
        let mut pairs = Vec::new();
        for arg in args {
            let Some((key, value)) = arg.split_once(":=") else {
                return Err(bad(arg, "expected KEY:=VALUE"));
            };
            match key {
                "__name" => name = value.to_string(),
                "__ns" => namespace = canonical_ns(value),
                "__master" => master_uri = Some(value.to_string()),
                "__ip" => ip = Some(value.to_string()),
                "__hostname" => hostname = Some(value.to_string()),
                "__log" => {}
                k if k.starts_with("__") => return Err(bad(arg, "unknown special key")),
                _ => {
                    if !is_legal(key) || !is_legal(value) {
                        return Err(bad(arg, "not a legal ROS name (letters, digits, _ and /)"));
                    }
                    pairs.push((key.to_string(), value.to_string()));
                }
            }
        }
        if !is_legal(&name) || name.contains('/') || name.starts_with('~') {
            return Err(bad(&format!("__name:={name}"), "a node name is one base name (letters, digits, _)"));
        }
        if !is_legal(&namespace) {
            return Err(bad(&format!("__ns:={namespace}"), "not a legal namespace"));
        }
        let node = join(&namespace, &name);
        let mut names = RosNames { namespace, node, master_uri, ip, hostname, remaps: Vec::new() };
        names.remaps = pairs.iter().map(|(from, to)| (names.expand(from), names.expand(to))).collect();
        Ok(names)
    }

    /// Resolves a name without remapping.
    fn expand(&self, name: &str) -> String {
        if name.starts_with('/') {
            name.trim_end_matches('/').to_string()
        } else if let Some(private) = name.strip_prefix('~') {
            join(&self.node, private.trim_start_matches('/'))
        } else {
            join(&self.namespace, name)
        }
    }

    /// Resolves a name, then applies the remappings (the last matching one wins).
    pub fn resolve(&self, name: &str) -> String {
        let full = self.expand(name);
        self.remaps.iter().rev().find(|(from, _)| *from == full).map(|(_, to)| to.clone()).unwrap_or(full)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(a: &[&str]) -> Vec<String> {
        a.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn resolution_follows_the_ros_names_page() {
        // The examples of wiki.ros.org/Names, node /wg/node1.
        let n = RosNames::from_args(&args(&["__ns:=/wg", "__name:=node1"]), None, "x").unwrap();
        assert_eq!(n.node, "/wg/node1");
        assert_eq!(n.resolve("bar"), "/wg/bar");
        assert_eq!(n.resolve("/bar"), "/bar");
        assert_eq!(n.resolve("~bar"), "/wg/node1/bar");
        let root = RosNames::from_args(&[], None, "node1").unwrap();
        assert_eq!((root.node.as_str(), root.resolve("bar").as_str()), ("/node1", "/bar"));
        // ROS_NAMESPACE, overridden by __ns.
        assert_eq!(RosNames::from_args(&[], Some("robot/"), "n").unwrap().resolve("tf"), "/robot/tf");
        assert_eq!(RosNames::from_args(&args(&["__ns:=/"]), Some("robot"), "n").unwrap().resolve("tf"), "/tf");
    }

    #[test]
    fn remappings_are_resolved_on_both_sides() {
        let n = RosNames::from_args(
            &args(&["__ns:=/pepper", "camera/color/image_raw:=/cam/rgb", "~markers:=viz", "/tf:=/tf_people"]),
            None,
            "pepper_kit",
        )
        .unwrap();
        assert_eq!(n.resolve("camera/color/image_raw"), "/cam/rgb");
        assert_eq!(n.resolve("/pepper/camera/color/image_raw"), "/cam/rgb");
        assert_eq!(n.resolve("~markers"), "/pepper/viz");
        assert_eq!(n.resolve("/tf"), "/tf_people");
        assert_eq!(n.resolve("camera/depth/image_rect_raw"), "/pepper/camera/depth/image_rect_raw");
    }

    #[test]
    fn special_keys_and_bad_arguments() {
        let n = RosNames::from_args(
            &args(&["__master:=http://robot:11311", "__ip:=10.0.0.2", "__log:=/tmp/x.log"]),
            None,
            "n",
        )
        .unwrap();
        assert_eq!(n.master_uri.as_deref(), Some("http://robot:11311"));
        assert_eq!(n.ip.as_deref(), Some("10.0.0.2"));
        for bad in ["camera", "__bogus:=1", "a b:=c", "x:=1y", "__name:=a/b"] {
            let e = RosNames::from_args(&args(&[bad]), None, "n").unwrap_err().to_string();
            assert!(e.contains("ROS argument"), "{bad}: {e}");
        }
        assert!(!is_legal("/a//b") && !is_legal("") && is_legal("/humans/bodies/b7/position"));
    }
}
