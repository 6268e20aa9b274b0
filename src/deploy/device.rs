//! The deploy steps on a Jetson over SSH (a [`Host`]): preflight (architecture, free space on
//! /opt, the provisioned unit), upload into `releases/.incoming-<hash8>` with the remote
//! `sha256sum -c`, the rename to `releases/<version>-<hash8>`, the atomic switch of `current`
//! (`ln -s` to a temporary name, then `mv -T`, one rename(2)), `systemctl restart`, the health
//! poll, and the switch back when unhealthy. Every command is an argument list.
//!
//! Interrupting (the `cancel` flag, Ctrl-C) before the switch leaves the old release current and
//! a staging folder the next deploy removes; after the switch, it rolls back like a failed
//! health check. One deploy, rollback or prune at a time per Jetson ([`super::lock`]).

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serde::Serialize;

use super::arch::check_binary_for;
use super::bundle::{Bundle, ReleaseInfo, parse_version, release_name};
use super::elf::{check_runs_on, elf_requirements};
use super::health::{Expectation, Probe, Verdict, judge};
use super::layout::{
    CURRENT, KIT, PREVIOUS, RELEASES, Release, SERVICE, STAGING_PREFIX, STATUS_FILE, UNIT_PATH, is_release_name,
    prune_plan, release_of_link,
};
use super::lock::{holder, with_lock};
use crate::error::{Error, Result};
use crate::remote::CommandOutput;
use crate::remote::sudo::{Host, Privilege};
use crate::ros::status_file::StatusFile;

/// What the command line reports as a deploy goes.
pub struct Hooks<'a> {
    /// A step starts (`"uploading"`, `"switching"`, ...) with a line for humans.
    pub step: &'a mut dyn FnMut(&str, &str),
    /// Bytes uploaded of the total.
    pub uploaded: &'a mut dyn FnMut(u64, u64),
}

/// How to judge and keep releases.
#[derive(Clone, Copy, Debug)]
pub struct Policy {
    /// How long the new release has to become healthy.
    pub timeout: Duration,
    /// The processed rate a healthy runtime reaches, Hz.
    pub min_rate: f64,
    /// Releases kept besides current and previous.
    pub keep: usize,
}

/// The status file counts as stale after this long (it is rewritten every second).
pub const MAX_STATUS_AGE_S: f64 = 3.0;
/// Headroom on /opt beyond the bundle's own size.
pub const DISK_MARGIN_BYTES: u64 = 64 << 20;

/// The outcome of a deploy or rollback.
#[derive(Clone, Debug, Serialize)]
pub struct Outcome {
    /// `deployed`, `unchanged` or `rolled-back`.
    pub result: String,
    pub release: String,
    pub previous: Option<String>,
    pub pruned: Vec<String>,
    /// The runtime's status file that showed it healthy.
    pub health: Option<StatusFile>,
}

fn ok_or_fail(host: &Host, what: &str, out: CommandOutput) -> Result<CommandOutput> {
    if out.success() { Ok(out) } else { Err(Error::runtime(format!("{what} on {}", host.name()), out.tail(6))) }
}

fn root(host: &mut Host, what: &str, argv: &[&str]) -> Result<CommandOutput> {
    let out = host.run_root(argv)?;
    ok_or_fail(host, what, out)
}

fn user(host: &mut Host, what: &str, argv: &[&str]) -> Result<CommandOutput> {
    let out = host.run(argv)?;
    ok_or_fail(host, what, out)
}

/// The free bytes in `df -P -B1` output (the second line's fourth column).
pub fn parse_df_avail(text: &str) -> Option<u64> {
    text.lines().nth(1)?.split_whitespace().nth(3)?.parse().ok()
}

/// `glibc 2.31` (getconf GNU_LIBC_VERSION) as `(2, 31)`.
pub fn parse_libc_version(text: &str) -> Option<(u32, u32)> {
    let v = text.trim().strip_prefix("glibc ")?;
    let (major, minor) = v.split_once('.')?;
    Some((major.parse().ok()?, minor.split('.').next()?.parse().ok()?))
}

/// Refuses a device the bundle cannot go on: another architecture, too little space on /opt,
/// or a runtime unit not (yet) installed by `provision` in the form deploy switches.
pub fn preflight(host: &mut Host, bundle: &Bundle, binary_name: &str) -> Result<()> {
    let arch = user(host, "uname -m", &["uname", "-m"])?.stdout_str();
    check_binary_for(&bundle.binary().data, binary_name, &arch)?;
    // The C library the binary was linked against must not be newer than the device's: a binary
    // linked on Debian 12 (glibc 2.36) does not start on JetPack 5 (Ubuntu 20.04, glibc 2.31).
    let libc = user(host, "getconf GNU_LIBC_VERSION", &["getconf", "GNU_LIBC_VERSION"])?.stdout_str();
    let device_glibc = parse_libc_version(&libc).ok_or_else(|| {
        Error::runtime(format!("getconf GNU_LIBC_VERSION on {}", host.name()), format!("unreadable output {libc:?}"))
    })?;
    let mut info = elf_requirements(&bundle.binary().data).map_err(|e| Error::input(Path::new(binary_name), e))?;
    info.name = binary_name.to_string();
    check_runs_on(&info, &arch, device_glibc)
        .map_err(|e| Error::input(Path::new(binary_name), e).with_hint("build it with tests/cross-build.sh"))?;
    let df = user(host, "df /opt", &["df", "-P", "-B1", "--", "/opt"])?;
    let avail = parse_df_avail(&String::from_utf8_lossy(&df.stdout))
        .ok_or_else(|| Error::runtime(format!("df /opt on {}", host.name()), "unreadable output"))?;
    let need = bundle.size() + DISK_MARGIN_BYTES;
    if avail < need {
        return Err(Error::runtime(
            format!("/opt on {}", host.name()),
            format!(
                "{} MB free, the release needs {} MB (with 64 MB to spare)",
                avail / 1_000_000,
                need.div_ceil(1_000_000)
            ),
        )
        .with_hint("free space on the Jetson (`pepper-kit deploy prune` removes old releases); nothing was written"));
    }
    let unit = host.read_root(UNIT_PATH)?.map(|b| String::from_utf8_lossy(&b).into_owned()).unwrap_or_default();
    if !unit.lines().any(|l| l.trim().starts_with(&format!("ExecStart={CURRENT}/bin/pepper-kit "))) {
        return Err(Error::runtime(
            format!("{UNIT_PATH} on {}", host.name()),
            format!("missing, or it does not run {CURRENT}/bin/pepper-kit"),
        )
        .with_hint("run `pepper-kit provision --host ...` first: it installs the runtime's unit, user and folders"));
    }
    Ok(())
}

/// The release a link names on the device; `None` when the link does not exist.
pub fn link_target(host: &mut Host, link: &str) -> Result<Option<String>> {
    let out = host.run(&["readlink", "--", link])?;
    Ok(if out.success() { release_of_link(&out.stdout_str()) } else { None })
}

/// The release.json of release `name`; `None` when missing or not the shared format.
pub fn release_info(host: &mut Host, name: &str) -> Result<Option<ReleaseInfo>> {
    let text = host.target.download(&format!("{RELEASES}/{name}/release.json"))?;
    Ok(text.and_then(|t| serde_json::from_slice(&t).ok()))
}

/// The entries of the releases folder (release folders and staging folders).
fn entries(host: &mut Host) -> Result<Vec<String>> {
    let out = host.run(&["ls", "-1A", "--", RELEASES])?;
    Ok(if out.success() { out.stdout_str().lines().map(String::from).collect() } else { Vec::new() })
}

/// The release folders with their release.json.
pub fn releases(host: &mut Host) -> Result<Vec<Release>> {
    let mut v = Vec::new();
    for name in entries(host)?.into_iter().filter(|n| is_release_name(n)) {
        let info = release_info(host, &name)?;
        v.push(Release { name, info });
    }
    Ok(v)
}

/// Points `link` at `releases/<name>` in one rename(2).
fn switch_link(host: &mut Host, link: &str, name: &str) -> Result<()> {
    host.replace_symlink(link, &format!("releases/{name}"))
}

fn remove_link(host: &mut Host, link: &str) -> Result<()> {
    root(host, "removing the link", &["rm", "-f", "--", link]).map(|_| ())
}

/// One look at the service and its status file, in one command.
pub fn probe(host: &mut Host) -> Result<Probe> {
    const SCRIPT: &str = "systemctl is-active \"$1\"; date +%s.%N; cat -- \"$2\" 2>/dev/null";
    let out = host.run(&["sh", "-c", SCRIPT, "sh", SERVICE, STATUS_FILE])?;
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let mut lines = text.splitn(3, '\n');
    let unit_state = lines.next().unwrap_or_default().trim().to_string();
    let device_now = lines.next().and_then(|l| l.trim().parse().ok()).unwrap_or(0.0);
    let rest = lines.next().unwrap_or_default().trim();
    let status = if rest.is_empty() {
        Err(format!("no status file {STATUS_FILE} yet"))
    } else {
        serde_json::from_str(rest)
            .map_err(|e| format!("the status file {STATUS_FILE} is not the runtime's format: {e}"))
    };
    Ok(Probe { unit_state, device_now, status })
}

fn device_clock(host: &mut Host) -> Result<f64> {
    let out = user(host, "date", &["date", "+%s.%N"])?;
    out.stdout_str().parse().map_err(|_| Error::runtime(format!("the clock of {}", host.name()), "unreadable date"))
}

fn journal_tail(host: &mut Host) -> String {
    match host.run_root(&["journalctl", "-u", SERVICE, "-n", "15", "--no-pager"]) {
        Ok(o) if o.success() => o.stdout_str(),
        _ => String::new(),
    }
}

/// Polls until the runtime is healthy (its status file), failed, or the policy's timeout.
fn await_health(host: &mut Host, policy: &Policy, since_unix: f64, cancel: &AtomicBool) -> Result<StatusFile, String> {
    let e = Expectation { min_rate: policy.min_rate, max_age_s: MAX_STATUS_AGE_S, since_unix };
    let deadline = Instant::now() + policy.timeout;
    loop {
        if cancel.load(Ordering::Relaxed) {
            return Err("interrupted (Ctrl-C) during the health check".into());
        }
        let p = probe(host).map_err(|e| e.to_string())?;
        match judge(&p, &e) {
            Verdict::Healthy => return p.status,
            Verdict::Failed(why) => return Err(why),
            Verdict::Waiting(why) if Instant::now() >= deadline => {
                return Err(format!("not healthy within {} s: {why}", policy.timeout.as_secs_f64()));
            }
            Verdict::Waiting(_) => {}
        }
        std::thread::sleep(Duration::from_millis(500));
    }
}

fn restart(host: &mut Host) -> Result<f64> {
    let since = device_clock(host)?;
    root(host, "systemctl restart", &["systemctl", "restart", SERVICE])?;
    Ok(since)
}

/// Makes `name` current and restarts; when it is not healthy, makes `fallback` current again
/// (or no release at all when there is none) and says why. `Ok` with the healthy status.
fn activate(
    host: &mut Host,
    name: &str,
    fallback: Option<&str>,
    policy: &Policy,
    cancel: &AtomicBool,
    hooks: &mut Hooks<'_>,
) -> Result<StatusFile> {
    (hooks.step)("switching", &format!("switching {CURRENT} to {name}"));
    switch_link(host, CURRENT, name)?;
    (hooks.step)("restarting", &format!("restarting {SERVICE}"));
    let since = restart(host)?;
    (hooks.step)("health", &format!("waiting up to {} s for {} Hz or more", policy.timeout.as_secs(), policy.min_rate));
    let why = match await_health(host, policy, since, cancel) {
        Ok(status) => return Ok(status),
        Err(why) => why,
    };
    let journal = journal_tail(host);
    let back = match fallback {
        Some(old) => {
            (hooks.step)("rolling-back", &format!("unhealthy ({why}); switching back to {old}"));
            switch_link(host, CURRENT, old)?;
            restart(host)?;
            let state = wait_active(host);
            format!("rolled back to {old} (the service is {state})")
        }
        None => {
            (hooks.step)("rolling-back", &format!("unhealthy ({why}); no earlier release to return to"));
            remove_link(host, CURRENT)?;
            let _ = host.run_root(&["systemctl", "stop", SERVICE]);
            "there was no earlier release: current removed and the service stopped".to_string()
        }
    };
    let journal = if journal.is_empty() { String::new() } else { format!("\nthe service's journal:\n{journal}") };
    Err(Error::CheckFailed(format!("release {name} on {} is unhealthy: {why}; {back}{journal}", host.name())))
}

/// The unit's state a few seconds after a restart (active, or what it became).
fn wait_active(host: &mut Host) -> String {
    let until = Instant::now() + Duration::from_secs(5);
    loop {
        let state = host.run(&["systemctl", "is-active", SERVICE]).map(|o| o.stdout_str()).unwrap_or_default();
        if state == "active" || Instant::now() >= until {
            return state;
        }
        std::thread::sleep(Duration::from_millis(250));
    }
}

/// Removes staging folders left by interrupted deploys.
fn remove_stale_staging(host: &mut Host) -> Result<()> {
    for name in entries(host)?.into_iter().filter(|n| n.starts_with(STAGING_PREFIX) && !n.contains('/')) {
        root(host, "removing an interrupted upload", &["rm", "-rf", "--", &format!("{RELEASES}/{name}")])?;
    }
    Ok(())
}

/// Uploads the bundle into a staging folder and checks it there; returns the staging path.
fn upload(host: &mut Host, bundle: &Bundle, hooks: &mut Hooks<'_>, cancel: &AtomicBool) -> Result<String> {
    let hash = bundle.hash();
    let staging = format!("{RELEASES}/{STAGING_PREFIX}{}", &hash[..8]);
    let mut dirs: Vec<String> =
        bundle.files.iter().filter_map(|f| f.rel.rsplit_once('/').map(|(d, _)| format!("{staging}/{d}"))).collect();
    dirs.sort();
    dirs.dedup();
    let mut mkdir = vec!["mkdir", "-p", "--"];
    mkdir.extend(dirs.iter().map(String::as_str));
    root(host, "making the release folder", &mkdir)?;
    if !matches!(host.privilege, Privilege::Root) {
        let owner = host.user.clone();
        root(host, "handing the staging folder to the login user", &["chown", "-R", "--", &owner, &staging])?;
    }
    let total = bundle.size();
    let mut done = 0u64;
    for f in &bundle.files {
        if cancel.load(Ordering::Relaxed) {
            return Err(Error::runtime("deploy", "interrupted during the upload; the current release is untouched"));
        }
        let uploaded = &mut *hooks.uploaded;
        let mut go_on = |n: u64| {
            uploaded(done + n, total);
            !cancel.load(Ordering::Relaxed)
        };
        host.target.upload_progress(&f.data, &format!("{staging}/{}", f.rel), f.mode, &mut go_on).map_err(|e| {
            if cancel.load(Ordering::Relaxed) {
                Error::runtime("deploy", "interrupted during the upload; the current release is untouched")
            } else {
                e
            }
        })?;
        done += f.data.len() as u64;
    }
    host.target.upload(bundle.manifest("").as_bytes(), &format!("{staging}/SHA256SUMS"), 0o644)?;
    let check = host.run(&["sh", "-c", "cd -- \"$1\" && sha256sum -c --strict --quiet SHA256SUMS", "sh", &staging])?;
    if !check.success() {
        return Err(Error::runtime(
            format!("the upload to {}", host.name()),
            format!("SHA-256 mismatch: {}", check.tail(6)),
        )
        .with_hint("the copy on the Jetson differs from the local files; deploy again"));
    }
    Ok(staging)
}

/// Deploys `bundle`: see the module's documentation. `confirm` is asked once the device passed
/// the preflight and before anything is written; `false` stops with nothing changed.
pub fn deploy(
    host: &mut Host,
    bundle: &Bundle,
    binary_name: &str,
    policy: &Policy,
    confirm: &mut dyn FnMut(&str) -> Result<bool>,
    cancel: &AtomicBool,
    hooks: &mut Hooks<'_>,
) -> Result<Outcome> {
    (hooks.step)("preflight", &format!("checking {}", host.name()));
    preflight(host, bundle, binary_name)?;
    let hash = bundle.hash();
    let current = link_target(host, CURRENT)?;
    let previous = link_target(host, PREVIOUS)?;
    if let Some(cur) = &current
        && release_info(host, cur)?.is_some_and(|i| i.hash == hash)
    {
        let p = probe(host)?;
        let e = Expectation { min_rate: policy.min_rate, max_age_s: MAX_STATUS_AGE_S, since_unix: 0.0 };
        if judge(&p, &e) == Verdict::Healthy {
            return Ok(Outcome {
                result: "unchanged".into(),
                release: cur.clone(),
                previous,
                pruned: Vec::new(),
                health: p.status.ok(),
            });
        }
    }
    let what = format!(
        "deploy {} MB to {} (current: {}); this restarts the robot's perception runtime",
        bundle.size().div_ceil(1_000_000),
        host.name(),
        current.as_deref().unwrap_or("none")
    );
    if !confirm(&what)? {
        return Err(Error::usage("not confirmed: nothing was changed"));
    }
    with_lock(host, &holder(), |host| install(host, bundle, current, previous, policy, cancel, hooks))
}

/// The writing half of [`deploy`], under the deploy lock.
fn install(
    host: &mut Host,
    bundle: &Bundle,
    current: Option<String>,
    previous: Option<String>,
    policy: &Policy,
    cancel: &AtomicBool,
    hooks: &mut Hooks<'_>,
) -> Result<Outcome> {
    let hash = bundle.hash();
    root(host, "making the releases folder", &["mkdir", "-p", "--", RELEASES])?;
    remove_stale_staging(host)?;
    (hooks.step)("uploading", &format!("uploading {} files", bundle.files.len()));
    let staging = upload(host, bundle, hooks, cancel)?;
    let version_out = host.run(&[&format!("{staging}/bin/pepper-kit"), "--version"])?;
    let version = parse_version(&version_out.stdout_str()).ok_or_else(|| {
        Error::runtime(
            format!("the uploaded binary on {}", host.name()),
            format!("does not run: {}", version_out.tail(4)),
        )
        .with_hint("build the binary for the Jetson's Ubuntu (glibc) and architecture")
    })?;
    let name = release_name(&version, &hash);
    let info = bundle.info(&version, device_clock(host)?);
    let json = serde_json::to_vec_pretty(&info).expect("release.json serialises");
    host.target.upload(&json, &format!("{staging}/release.json"), 0o644)?;
    let final_dir = format!("{RELEASES}/{name}");
    if cancel.load(Ordering::Relaxed) {
        return Err(Error::runtime("deploy", "interrupted before the switch; the current release is untouched"));
    }
    root(host, "sealing the release", &["chown", "-R", "root:root", "--", &staging])?;
    root(host, "sealing the release", &["chmod", "-R", "go-w", "--", &staging])?;
    if release_info(host, &name)?.is_some_and(|i| i.hash == hash) {
        // Deployed before (and maybe rolled back from): the same files, kept as they were.
        root(host, "removing the duplicate upload", &["rm", "-rf", "--", &staging])?;
    } else {
        root(host, "completing the release folder", &["mv", "-T", "--", &staging, &final_dir])?;
    }
    // Back to the release that was current; when this one already was (a redeploy of an
    // unhealthy release), to the previous one.
    let fallback = match current {
        Some(c) if c != name => Some(c),
        _ => previous.clone().filter(|p| *p != name),
    };
    let health = activate(host, &name, fallback.as_deref(), policy, cancel, hooks)?;
    let previous = match fallback {
        Some(old) => {
            switch_link(host, PREVIOUS, &old)?;
            Some(old)
        }
        None => previous,
    };
    let pruned = prune(host, policy.keep)?;
    Ok(Outcome { result: "deployed".into(), release: name, previous, pruned, health: Some(health) })
}

/// Switches back to the previous release (current and previous swap), health-checked; when the
/// previous one is unhealthy, the current one is restored.
pub fn rollback(
    host: &mut Host,
    policy: &Policy,
    confirm: &mut dyn FnMut(&str) -> Result<bool>,
    cancel: &AtomicBool,
    hooks: &mut Hooks<'_>,
) -> Result<Outcome> {
    let current = link_target(host, CURRENT)?;
    let Some(previous) = link_target(host, PREVIOUS)?.filter(|p| Some(p) != current.as_ref()) else {
        return Err(Error::usage(format!("{} has no previous release to roll back to", host.name()))
            .with_hint("`pepper-kit deploy status` lists the releases"));
    };
    if !confirm(&format!(
        "roll {} back from {} to {previous}; this restarts the robot's perception runtime",
        host.name(),
        current.as_deref().unwrap_or("none")
    ))? {
        return Err(Error::usage("not confirmed: nothing was changed"));
    }
    let health = with_lock(host, &holder(), |host| {
        let health = activate(host, &previous, current.as_deref(), policy, cancel, hooks)?;
        if let Some(cur) = &current {
            switch_link(host, PREVIOUS, cur)?;
        }
        Ok(health)
    })?;
    Ok(Outcome {
        result: "rolled-back".into(),
        release: previous,
        previous: current,
        pruned: Vec::new(),
        health: Some(health),
    })
}

/// [`prune`] on its own (`deploy prune`), under the deploy lock.
pub fn prune_alone(host: &mut Host, keep: usize) -> Result<Vec<String>> {
    with_lock(host, &holder(), |host| prune(host, keep))
}

/// Removes all but the newest `keep` releases, never current nor previous; returns their names.
pub fn prune(host: &mut Host, keep: usize) -> Result<Vec<String>> {
    let all = releases(host)?;
    let (current, previous) = (link_target(host, CURRENT)?, link_target(host, PREVIOUS)?);
    let doomed = prune_plan(&all, current.as_deref(), previous.as_deref(), keep);
    for name in &doomed {
        root(host, "pruning a release", &["rm", "-rf", "--", &format!("{RELEASES}/{name}")])?;
    }
    Ok(doomed)
}

/// What `deploy status` reports.
#[derive(Clone, Debug, Serialize)]
pub struct DeviceStatus {
    pub host: String,
    pub current: Option<String>,
    pub previous: Option<String>,
    /// Newest first.
    pub releases: Vec<Release>,
    pub service: String,
    pub runtime: Option<StatusFile>,
    /// Why there is no status: the file is missing or unreadable.
    pub runtime_note: Option<String>,
    pub kit_dir: &'static str,
}

/// The releases, the links, the service and the runtime's status file.
pub fn status(host: &mut Host) -> Result<DeviceStatus> {
    let all = releases(host)?;
    let releases = super::layout::newest_first(&all).into_iter().cloned().collect();
    let p = probe(host)?;
    let (runtime, runtime_note) = match p.status {
        Ok(s) => (Some(s), None),
        Err(why) => (None, Some(why)),
    };
    Ok(DeviceStatus {
        host: host.name(),
        current: link_target(host, CURRENT)?,
        previous: link_target(host, PREVIOUS)?,
        releases,
        service: p.unit_state,
        runtime,
        runtime_note,
        kit_dir: KIT,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn getconfs_glibc_line_is_read() {
        assert_eq!(parse_libc_version("glibc 2.31\n"), Some((2, 31)));
        assert_eq!(parse_libc_version("glibc 2.35"), Some((2, 35)));
        assert_eq!(parse_libc_version("glibc 2.39.9000"), Some((2, 39)));
        assert_eq!(parse_libc_version("musl"), None);
        assert_eq!(parse_libc_version(""), None);
    }

    #[test]
    fn df_gives_the_available_bytes() {
        // `df -P -B1 /opt` of GNU coreutils 8.30 (Ubuntu 20.04).
        let text = "Filesystem        1-blocks        Used   Available Capacity Mounted on\n\
                    /dev/nvme0n1p1 250375106560 18213146624 219349610496       8% /\n";
        assert_eq!(parse_df_avail(text), Some(219_349_610_496));
        assert_eq!(parse_df_avail("Filesystem\n"), None);
    }
}
