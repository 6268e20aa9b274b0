//! `pepper-kit deploy`: installs a release on the Jetson and health-checks it, rolling back when
//! unhealthy; `deploy status`, `deploy rollback`, `deploy prune`. Consent: a deploy or rollback
//! restarts the robot's runtime and pruning deletes releases, so each needs `--yes` or a typed
//! `yes` on a terminal (refused without either, exit 2).

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Duration;

use clap::{Args, Subcommand};

use super::Output;
use super::connect::{ConnectArgs, host};
use super::flash_cmd::{bar, cancel_flag, confirm_terminal};
use crate::config::Settings;
use crate::deploy::bundle::{Sources, assemble};
use crate::deploy::device::{self, Hooks, Outcome, Policy};
use crate::deploy::layout::DEFAULT_KEEP;
use crate::error::{Error, Result};
use crate::remote::sudo::Host;

#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct DeployArgs {
    #[command(subcommand)]
    pub command: Option<DeployCommand>,
    #[command(flatten)]
    pub release: ReleaseArgs,
}

#[derive(Debug, Subcommand)]
pub enum DeployCommand {
    /// The releases on the Jetson, which is current and previous, the service and the runtime's status.
    Status(StatusArgs),
    /// Switch back to the previous release (health-checked; restored when that one is unhealthy too).
    Rollback(RollbackArgs),
    /// Remove old releases: all but the newest N, never the current or previous one.
    Prune(PruneArgs),
}

/// The health check and what to keep.
#[derive(Debug, Args, Clone)]
pub struct PolicyArgs {
    /// Seconds the new release has to become healthy.
    #[arg(long, default_value_t = 60, value_name = "SECONDS")]
    pub timeout: u64,
    /// The processed rate (frames per second) of a healthy runtime.
    #[arg(long, default_value_t = 1.0, value_name = "HZ")]
    pub min_rate: f64,
    /// Releases kept besides the current and previous one.
    #[arg(long, default_value_t = DEFAULT_KEEP, value_name = "N")]
    pub keep: usize,
}

impl PolicyArgs {
    fn policy(&self) -> Result<Policy> {
        if !(self.min_rate.is_finite() && self.min_rate >= 0.0) {
            return Err(Error::usage(format!("--min-rate {} must be a rate in Hz, 0 or more", self.min_rate)));
        }
        Ok(Policy { timeout: Duration::from_secs(self.timeout), min_rate: self.min_rate, keep: self.keep })
    }
}

#[derive(Debug, Args)]
pub struct ReleaseArgs {
    #[command(flatten)]
    pub connect: ConnectArgs,
    /// The pepper-kit binary to deploy, for the Jetson's architecture [default: this program].
    #[arg(long, value_name = "FILE")]
    pub binary: Option<PathBuf>,
    /// The pose model to ship [default: detect.model of the settings].
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// The runtime settings to ship as share/pepper-kit.toml [default: the built-in defaults].
    #[arg(long, value_name = "FILE")]
    pub settings: Option<PathBuf>,
    /// Camera extrinsics to ship (share/extrinsics.yaml; the shipped settings name them).
    #[arg(long, value_name = "FILE")]
    pub extrinsics: Option<PathBuf>,
    /// Deploy without asking (a deploy restarts the robot's perception runtime).
    #[arg(long)]
    pub yes: bool,
    #[command(flatten)]
    pub policy: PolicyArgs,
}

#[derive(Debug, Args)]
pub struct StatusArgs {
    #[command(flatten)]
    pub connect: ConnectArgs,
}

#[derive(Debug, Args)]
pub struct RollbackArgs {
    #[command(flatten)]
    pub connect: ConnectArgs,
    /// Roll back without asking (it restarts the robot's perception runtime).
    #[arg(long)]
    pub yes: bool,
    #[command(flatten)]
    pub policy: PolicyArgs,
}

#[derive(Debug, Args)]
pub struct PruneArgs {
    #[command(flatten)]
    pub connect: ConnectArgs,
    /// Releases kept besides the current and previous one.
    #[arg(long, default_value_t = DEFAULT_KEEP, value_name = "N")]
    pub keep: usize,
    /// Delete without asking.
    #[arg(long)]
    pub yes: bool,
}

pub fn run(args: DeployArgs, settings: &Settings, out: &Output) -> Result<()> {
    match args.command {
        None => deploy(args.release, settings, out),
        Some(DeployCommand::Status(a)) => status(a, settings, out),
        Some(DeployCommand::Rollback(a)) => rollback(a, settings, out),
        Some(DeployCommand::Prune(a)) => prune(a, settings, out),
    }
}

/// The one Jetson of a deploy command.
fn one_host(connect: &ConnectArgs, settings: &Settings) -> Result<Host> {
    if connect.hosts.len() != 1 {
        return Err(Error::usage("deploy acts on one Jetson").with_hint("give one --host"));
    }
    host(connect.targets(settings)?.remove(0).1)
}

/// Refuses at once when consent can be neither given nor asked for.
fn require_consent_possible(yes: bool) -> Result<()> {
    if !yes && !std::io::stdin().is_terminal() {
        return Err(Error::usage("refusing without --yes: standard input is not a terminal, so nobody can confirm")
            .with_hint("this restarts the robot's perception runtime; add --yes when that is wanted"));
    }
    Ok(())
}

fn consent(yes: bool) -> impl FnMut(&str) -> Result<bool> {
    move |what: &str| if yes { Ok(true) } else { confirm_terminal(&format!("{what}.\nType yes to continue: "), "yes") }
}

fn report(out: &Output, outcome: &Outcome) {
    out.record(&serde_json::json!({"event": "done", "outcome": outcome}));
    let rate = outcome.health.as_ref().map(|h| format!(", processing {:.1} Hz on {}", h.processed_hz, h.provider));
    out.text(format!(
        "{}: {}{}{}",
        outcome.result,
        outcome.release,
        rate.unwrap_or_default(),
        if outcome.pruned.is_empty() { String::new() } else { format!("; pruned {}", outcome.pruned.join(", ")) }
    ));
}

fn deploy(a: ReleaseArgs, settings: &Settings, out: &Output) -> Result<()> {
    let policy = a.policy.policy()?;
    require_consent_possible(a.yes)?;
    let binary = match &a.binary {
        Some(b) => b.clone(),
        None => std::env::current_exe().map_err(|e| Error::runtime("this program's path", e.to_string()))?,
    };
    let shipped = match &a.settings {
        Some(p) => Settings::parse(&std::fs::read_to_string(p).map_err(|e| Error::io(p, e))?, p)?,
        None => Settings::default(),
    };
    let model = a.model.clone().unwrap_or_else(|| crate::config::resolve_data_path(&settings.detect.model));
    let bundle =
        assemble(&Sources { binary: binary.clone(), model, settings: shipped, extrinsics: a.extrinsics.clone() })?;
    let mut h = one_host(&a.connect, settings)?;
    let cancel = cancel_flag();
    let pb = bar(out);
    pb.set_prefix("upload");
    let mut step = |id: &str, text: &str| {
        out.record(&serde_json::json!({"event": "step", "step": id, "text": text}));
        if !out.json {
            pb.suspend(|| eprintln!("{text}"));
        }
    };
    let mut uploaded = |n: u64, total: u64| {
        pb.set_length(total);
        pb.set_position(n);
    };
    let mut hooks = Hooks { step: &mut step, uploaded: &mut uploaded };
    let r = device::deploy(
        &mut h,
        &bundle,
        &binary.display().to_string(),
        &policy,
        &mut consent(a.yes),
        &cancel,
        &mut hooks,
    );
    pb.finish_and_clear();
    report(out, &r?);
    Ok(())
}

fn status(a: StatusArgs, settings: &Settings, out: &Output) -> Result<()> {
    let mut h = one_host(&a.connect, settings)?;
    let s = device::status(&mut h)?;
    out.record(&serde_json::json!({"event": "status", "status": s}));
    let mut text = format!("{}: service {}\n", s.host, s.service);
    for r in &s.releases {
        let mark = if Some(&r.name) == s.current.as_ref() {
            "current"
        } else if Some(&r.name) == s.previous.as_ref() {
            "previous"
        } else {
            ""
        };
        let when =
            r.info.as_ref().map_or("no release.json".to_string(), |i| format!("deployed at {:.0}", i.deployed_unix));
        text.push_str(&format!("  {:<24} {:<8} {when}\n", r.name, mark));
    }
    match (&s.runtime, &s.runtime_note) {
        (Some(rt), _) => text.push_str(&format!(
            "runtime pid {}: in {:.1} Hz, processed {:.1} Hz, {} drops, {} people, {}, last error: {}",
            rt.pid,
            rt.input_hz,
            rt.processed_hz,
            rt.drops,
            rt.people,
            rt.provider,
            rt.last_error.as_deref().unwrap_or("none")
        )),
        (None, Some(note)) => text.push_str(&format!("runtime: {note}")),
        (None, None) => {}
    }
    out.text(text.trim_end());
    Ok(())
}

fn rollback(a: RollbackArgs, settings: &Settings, out: &Output) -> Result<()> {
    let policy = a.policy.policy()?;
    require_consent_possible(a.yes)?;
    let mut h = one_host(&a.connect, settings)?;
    let cancel = cancel_flag();
    let mut step = |id: &str, text: &str| {
        out.record(&serde_json::json!({"event": "step", "step": id, "text": text}));
        if !out.json {
            eprintln!("{text}");
        }
    };
    let mut hooks = Hooks { step: &mut step, uploaded: &mut |_, _| {} };
    let outcome = device::rollback(&mut h, &policy, &mut consent(a.yes), &cancel, &mut hooks)?;
    report(out, &outcome);
    Ok(())
}

fn prune(a: PruneArgs, settings: &Settings, out: &Output) -> Result<()> {
    require_consent_possible(a.yes)?;
    let mut h = one_host(&a.connect, settings)?;
    if !consent(a.yes)(&format!("remove all but the newest {} releases on {}", a.keep, h.name()))? {
        return Err(Error::usage("not confirmed: nothing was removed"));
    }
    let pruned = device::prune_alone(&mut h, a.keep)?;
    out.record(&serde_json::json!({"event": "pruned", "pruned": pruned}));
    out.text(if pruned.is_empty() { "nothing to prune".to_string() } else { format!("pruned {}", pruned.join(", ")) });
    Ok(())
}
