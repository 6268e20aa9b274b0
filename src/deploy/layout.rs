//! The deployed layout on the Jetson (the shared format): `/opt/pepper-kit/releases/<name>/`
//! folders, the `current` link to the active one and `previous` to the one before (what
//! `rollback` returns to), a release being uploaded under `releases/.incoming-<name>` (never
//! listed as a release), and the pure decisions on them: which releases pruning removes.
//! Calibration and engines live beside, never inside a release, so they survive deploys.

use serde::Serialize;

use super::bundle::ReleaseInfo;

pub const KIT: &str = "/opt/pepper-kit";
pub const RELEASES: &str = "/opt/pepper-kit/releases";
pub const CURRENT: &str = "/opt/pepper-kit/current";
pub const PREVIOUS: &str = "/opt/pepper-kit/previous";
pub const STATUS_FILE: &str = "/run/pepper-kit/status.json";
pub const SERVICE: &str = "pepper-kit.service";
/// The lock one deploy (or rollback, or prune) at a time holds (see `deploy::lock`).
pub const DEPLOY_LOCK: &str = "/opt/pepper-kit/.deploy.lock";
pub const UNIT_PATH: &str = "/etc/systemd/system/pepper-kit.service";
/// A release folder being uploaded: `releases/.incoming-<name>`, renamed when complete.
pub const STAGING_PREFIX: &str = ".incoming-";

/// The default number of releases kept besides the current and previous one.
pub const DEFAULT_KEEP: usize = 3;

/// One release folder on the device.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Release {
    pub name: String,
    /// Its release.json; `None` when missing or unreadable.
    pub info: Option<ReleaseInfo>,
}

/// A release folder name: version and hash characters only, not hidden (a staging folder).
pub fn is_release_name(name: &str) -> bool {
    !name.is_empty() && !name.starts_with('.') && name.chars().all(|c| c.is_ascii_alphanumeric() || ".-+_".contains(c))
}

/// The release a link's target names (`releases/NAME` or an absolute path to it).
pub fn release_of_link(target: &str) -> Option<String> {
    let name = target.trim().trim_end_matches('/').rsplit('/').next()?;
    is_release_name(name).then(|| name.to_string())
}

/// The releases newest first: by `deployed_unix`, those without release.json last, then by name.
pub fn newest_first(releases: &[Release]) -> Vec<&Release> {
    let mut v: Vec<&Release> = releases.iter().collect();
    v.sort_by(|a, b| {
        let t = |r: &Release| r.info.as_ref().map_or(f64::NEG_INFINITY, |i| i.deployed_unix);
        t(b).total_cmp(&t(a)).then_with(|| b.name.cmp(&a.name))
    });
    v
}

/// The releases pruning removes: all but the newest `keep`, never `current` nor `previous`.
pub fn prune_plan(releases: &[Release], current: Option<&str>, previous: Option<&str>, keep: usize) -> Vec<String> {
    newest_first(releases)
        .into_iter()
        .skip(keep)
        .filter(|r| Some(r.name.as_str()) != current && Some(r.name.as_str()) != previous)
        .map(|r| r.name.clone())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(name: &str, t: Option<f64>) -> Release {
        Release {
            name: name.into(),
            info: t.map(|deployed_unix| ReleaseInfo {
                version: "0.1.0".into(),
                hash: "0".repeat(64),
                sha256_binary: "0".repeat(64),
                built_unix: 0.0,
                deployed_unix,
            }),
        }
    }

    #[test]
    fn pruning_keeps_the_newest_and_never_current_or_previous() {
        // Deployed in the order a, b, c, d, e; rolled back so that current is the old b.
        let all = vec![
            rel("e", Some(5.0)),
            rel("a", Some(1.0)),
            rel("c", Some(3.0)),
            rel("b", Some(2.0)),
            rel("d", Some(4.0)),
        ];
        assert_eq!(prune_plan(&all, Some("b"), Some("e"), 2), vec!["c", "a"]);
        assert_eq!(prune_plan(&all, Some("e"), Some("d"), 3), vec!["b", "a"]);
        assert!(prune_plan(&all, None, None, 5).is_empty());
        // keep 0 still keeps current and previous.
        assert_eq!(prune_plan(&all, Some("a"), Some("b"), 0), vec!["e", "d", "c"]);
        // A folder without release.json counts as the oldest.
        let odd = vec![rel("x", None), rel("a", Some(1.0))];
        assert_eq!(prune_plan(&odd, None, None, 1), vec!["x"]);
    }

    #[test]
    fn staging_folders_are_not_releases() {
        assert!(is_release_name("0.1.0-1a2b3c4d"));
        assert!(!is_release_name(".incoming-0.1.0-1a2b3c4d"));
        assert!(!is_release_name("a b"));
        assert_eq!(release_of_link("releases/0.1.0-1a2b3c4d\n").as_deref(), Some("0.1.0-1a2b3c4d"));
        assert_eq!(release_of_link("/opt/pepper-kit/releases/0.1.0-1a2b3c4d/").as_deref(), Some("0.1.0-1a2b3c4d"));
        assert_eq!(release_of_link(""), None);
    }
}
