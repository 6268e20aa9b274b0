//! `pepper-kit provision`: turn a flashed Jetson into the kit's perception box, idempotently.
//!
//! Each [`Step`] reads the facts and the live state, compares them with the wanted state (the
//! files of `provisioning/`, compiled in) and plans nothing or a change (exact commands and file
//! diffs). `--check` stops at the plan. The technician's strings are checked first
//! ([`Wanted::validate`], [`input`]): nothing runs when one is malformed. Applying runs the actions,
//! then plans again: a step that still wants a change did not converge and fails. A failed
//! step stops its host with the command, its exit status and the tail of its output; a rerun
//! resumes, since every step checks before it acts.

pub mod input;
pub mod job;
pub mod onnxruntime;
pub mod settings;
pub mod sources;
pub mod steps;
pub mod systemd;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::remote::facts::Facts;
use crate::remote::secret::Secret;
use crate::remote::sudo::{Host, show};
use crate::remote::{RunOptions, StreamKind};

/// The longest one action of a step may take before it is called failed: a source build on the
/// Jetson (a job, re-attached to if the link drops) or a command such as a large apt install.
const ACTION_TIME_LIMIT: std::time::Duration = std::time::Duration::from_secs(4 * 3600);

/// What the technician wants on the Jetson. `Debug` shows no secret.
#[derive(Clone, Debug)]
pub struct Wanted {
    pub hostname: Option<String>,
    /// Public key lines for the login user's authorized_keys ([`input::parse_public_keys`]).
    pub authorize_keys: Vec<String>,
    /// The nvpmodel mode by name (`15W`).
    pub power_mode: String,
    pub swap_mib: u64,
    /// The Jetson's side of the Pepper link.
    pub link_interface: String,
    pub link_address: String,
    pub pepper_ip: String,
    /// NAOqi version of the robot: 2.9 uses port 9503 with credentials, older 9559.
    pub naoqi_version: String,
    pub naoqi_user: String,
    pub naoqi_password: Option<Secret>,
    /// `[provision]` of the settings: mirrors and choices.
    pub provision: settings::ProvisionSettings,
}

/// The defaults of `provision`'s flags (also what `doctor` plans provision's checks with).
pub mod defaults {
    pub const SWAP_MIB: u64 = 4096;
    pub const LINK_INTERFACE: &str = "eth0";
    pub const LINK_ADDRESS: &str = "192.168.100.2/24";
    pub const PEPPER_IP: &str = "192.168.100.1";
    pub const NAOQI_VERSION: &str = "2.9";
    pub const NAOQI_USER: &str = "nao";
}

impl Wanted {
    /// The wishes of a `provision` run with its default flags, `power_mode` and the settings'
    /// `[provision]`: what the doctor plans provision's read-only checks against.
    pub fn defaults(power_mode: &str, provision: settings::ProvisionSettings) -> Wanted {
        Wanted {
            hostname: None,
            authorize_keys: vec![],
            power_mode: power_mode.to_string(),
            swap_mib: defaults::SWAP_MIB,
            link_interface: defaults::LINK_INTERFACE.into(),
            link_address: defaults::LINK_ADDRESS.into(),
            pepper_ip: defaults::PEPPER_IP.into(),
            naoqi_version: defaults::NAOQI_VERSION.into(),
            naoqi_user: defaults::NAOQI_USER.into(),
            naoqi_password: None,
            provision,
        }
    }

    /// Refuses any string that would be malformed in the file it goes into: the hostname
    /// (`/etc/hostname`, `/etc/hosts`), the keys (authorized_keys), the interface and addresses
    /// (the NetworkManager keyfile, naoqi.conf, ros.env), the NAOqi version, user and password
    /// (naoqi.conf, the credentials). Run before anything touches the Jetson.
    pub fn validate(&self) -> Result<()> {
        if let Some(h) = &self.hostname
            && !input::valid_hostname(h)
        {
            return Err(Error::usage(format!("--hostname {h:?} is not a valid hostname")).with_hint(
                "letters, digits and '-', labels of at most 63 separated by dots, not starting or ending with '-'",
            ));
        }
        for k in &self.authorize_keys {
            input::parse_public_keys("--authorize-key", k)?;
        }
        input::plain_text("--power-mode", &self.power_mode)?;
        if !input::valid_interface(&self.link_interface) {
            return Err(Error::usage(format!(
                "--link-interface {:?} is not a network interface name",
                self.link_interface
            ))
            .with_hint("1 to 15 letters, digits, '-', '_' or '.', as `ip link` shows it (eth0, enP8p1s0)"));
        }
        input::parse_ipv4_cidr("--link-address", &self.link_address)?;
        input::parse_ipv4("--pepper-ip", &self.pepper_ip)?;
        let v = &self.naoqi_version;
        if v.is_empty() || v.split('.').any(|p| p.is_empty() || !p.bytes().all(|b| b.is_ascii_digit())) {
            return Err(Error::usage(format!("--naoqi-version {v:?} is not a version"))
                .with_hint("numbers separated by dots, e.g. 2.9 or 2.5.10"));
        }
        if !input::valid_user(&self.naoqi_user) {
            return Err(Error::usage(format!("--naoqi-user {:?} is not a valid user name", self.naoqi_user))
                .with_hint("lower-case letters, digits, '_' and '-', starting with a letter or '_', at most 32"));
        }
        if let Some(pw) = &self.naoqi_password {
            input::plain_text("PEPPER_KIT_NAOQI_PASSWORD", pw.expose())?;
        }
        Ok(())
    }
}

/// One thing to do.
#[derive(Clone, Debug, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Action {
    /// Write a file as root with a mode and owner.
    Write {
        path: String,
        #[serde(skip)]
        content: Vec<u8>,
        mode: u32,
        owner: String,
        group: String,
    },
    /// Run a command as root.
    Run { argv: Vec<String> },
    /// Run a long command as root in a transient unit that outlives the session ([`job`]).
    Job(job::Job),
}

impl Action {
    pub fn run(argv: &[&str]) -> Action {
        Action::Run { argv: argv.iter().map(|s| s.to_string()).collect() }
    }

    /// The action as a technician would type it.
    pub fn describe(&self) -> String {
        match self {
            Action::Write { path, mode, owner, group, content } => {
                format!("write {path} ({} bytes, mode {mode:04o}, {owner}:{group})", content.len())
            }
            Action::Run { argv } => show(argv),
            Action::Job(j) => j.describe(),
        }
    }
}

/// A file's change, before and after.
#[derive(Clone, Debug, Serialize)]
pub struct FileDiff {
    pub path: String,
    /// A unified diff (secrets replaced by a note).
    pub diff: String,
}

/// What a step would do.
#[derive(Clone, Debug, Default)]
pub struct Plan {
    pub actions: Vec<Action>,
    pub diffs: Vec<FileDiff>,
    /// Why the change is needed.
    pub reason: Vec<String>,
    /// Set when the step does not apply here.
    pub skip: Option<String>,
    /// Something the technician should know that the step cannot change (shown as its note).
    pub note: Option<String>,
    /// How long the change takes when it is not the step's usual [`Step::expected_min`].
    pub expected_minutes: Option<u32>,
}

impl Plan {
    pub fn unchanged() -> Plan {
        Plan::default()
    }

    pub fn is_unchanged(&self) -> bool {
        self.actions.is_empty()
    }

    pub fn skip(reason: impl Into<String>) -> Plan {
        Plan { skip: Some(reason.into()), ..Default::default() }
    }

    pub fn add(&mut self, reason: impl Into<String>, actions: impl IntoIterator<Item = Action>) {
        self.reason.push(reason.into());
        self.actions.extend(actions);
    }

    pub fn merge(&mut self, other: Plan) {
        self.note = self.note.take().or(other.note);
        self.expected_minutes = self.expected_minutes.max(other.expected_minutes);
        self.actions.extend(other.actions);
        self.diffs.extend(other.diffs);
        self.reason.extend(other.reason);
    }
}

/// What a step reads while planning.
pub struct Ctx<'a> {
    pub host: &'a mut Host,
    pub facts: &'a Facts,
    pub wanted: &'a Wanted,
}

/// One provisioning step.
pub struct Step {
    pub id: &'static str,
    pub title: &'static str,
    pub plan: fn(&mut Ctx) -> Result<Plan>,
    /// Rough minutes when the step changes something: on JetPack 5 (Ubuntu 20.04), on JetPack 6.
    pub expected_min: [u32; 2],
}

impl Step {
    /// [`Step::expected_min`] on the release of `facts`.
    pub fn expected_minutes(&self, facts: &Facts) -> u32 {
        self.expected_min[usize::from(facts.os_version != "20.04")]
    }
}

/// The outcome of a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Status {
    Unchanged,
    Changed,
    WouldChange,
    Skipped,
    Failed,
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Status::Unchanged => "unchanged",
            Status::Changed => "changed",
            Status::WouldChange => "would change",
            Status::Skipped => "skipped",
            Status::Failed => "FAILED",
        })
    }
}

/// One step's report.
#[derive(Clone, Debug, Serialize)]
pub struct StepReport {
    pub event: &'static str,
    pub host: String,
    pub step: &'static str,
    pub title: &'static str,
    pub status: Status,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub reason: Vec<String>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub commands: Vec<String>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub diffs: Vec<FileDiff>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    /// Rough minutes the change takes (or took) on an Orin Nano, when it changes something.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub expected_minutes: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failure: Option<Failure>,
}

/// Why a step failed.
#[derive(Clone, Debug, Serialize)]
pub struct Failure {
    pub command: String,
    pub exit_status: Option<i32>,
    pub output_tail: String,
    pub message: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hint: Option<String>,
}

/// How to run the steps.
#[derive(Clone, Copy, Debug, Default)]
pub struct Mode {
    /// Plan only.
    pub check: bool,
}

/// Refuses a host that is not a Jetson, before anything changes.
pub fn require_jetson(facts: &Facts) -> Result<()> {
    if facts.is_jetson() {
        return Ok(());
    }
    Err(Error::CheckFailed(format!(
        "{} is not a Jetson (no /etc/nv_tegra_release; {} {} on {}): refusing to provision it, nothing was changed",
        facts.target, facts.os_id, facts.os_version, facts.arch
    )))
}

/// Runs every step on one host, calling `report` after each. Stops at the first failure.
pub fn provision_host(
    host: &mut Host,
    facts: &Facts,
    wanted: &Wanted,
    mode: Mode,
    progress: &mut dyn FnMut(&Step, &str),
    report: &mut dyn FnMut(&StepReport),
) -> Result<Vec<StepReport>> {
    wanted.validate()?;
    require_jetson(facts)?;
    let mut reports = Vec::new();
    for step in steps::all() {
        progress(step, "checking");
        let r = run_step(host, facts, wanted, mode, step, progress);
        report(&r);
        let failed = r.status == Status::Failed;
        reports.push(r);
        if failed {
            break;
        }
    }
    Ok(reports)
}

fn run_step(
    host: &mut Host,
    facts: &Facts,
    wanted: &Wanted,
    mode: Mode,
    step: &Step,
    progress: &mut dyn FnMut(&Step, &str),
) -> StepReport {
    let name = host.name();
    let mut rep = StepReport {
        event: "step",
        host: name,
        step: step.id,
        title: step.title,
        status: Status::Unchanged,
        reason: vec![],
        commands: vec![],
        diffs: vec![],
        note: None,
        expected_minutes: None,
        failure: None,
    };
    let fail = |rep: &mut StepReport, e: &Error, command: String, status: Option<i32>, tail: String| {
        rep.status = Status::Failed;
        rep.failure = Some(Failure {
            command,
            exit_status: status,
            output_tail: tail,
            message: e.to_string(),
            hint: e.hint().map(str::to_string),
        });
    };
    let plan = match (step.plan)(&mut Ctx { host: &mut *host, facts, wanted }) {
        Ok(p) => p,
        Err(e) => {
            fail(&mut rep, &e, String::new(), None, String::new());
            return rep;
        }
    };
    rep.reason = plan.reason.clone();
    rep.commands = plan.actions.iter().map(Action::describe).collect();
    rep.diffs = plan.diffs.clone();
    if let Some(s) = plan.skip {
        rep.status = Status::Skipped;
        rep.note = Some(s);
        return rep;
    }
    rep.note = plan.note.clone();
    if plan.is_unchanged() {
        return rep;
    }
    let expected = plan.expected_minutes.unwrap_or_else(|| step.expected_minutes(facts));
    rep.expected_minutes = Some(expected);
    if mode.check {
        rep.status = Status::WouldChange;
        return rep;
    }
    let eta = match expected {
        0 => String::new(),
        m => format!(" (expected ~{m} min)"),
    };
    for action in &plan.actions {
        progress(step, &format!("{}{eta}", action.describe()));
        match action {
            Action::Job(j) => {
                let mut on_progress = |what: &str| progress(step, what);
                // Polled often at first (a quick build), then every 5 s.
                match job::run(host, j, std::time::Duration::from_secs(5), ACTION_TIME_LIMIT, &mut on_progress) {
                    Ok(job::Outcome::Done { reattached, seconds }) => {
                        let how = if reattached { "re-attached, finished" } else { "finished" };
                        rep.note = Some(format!("{} {how} after {:.1} min", j.unit(), seconds / 60.0));
                    }
                    Ok(job::Outcome::Failed { status, tail, message }) => {
                        let e = Error::runtime(j.name.clone(), message);
                        fail(&mut rep, &e, j.describe(), status, tail);
                        return rep;
                    }
                    Err(e) => {
                        fail(&mut rep, &e, j.describe(), None, String::new());
                        return rep;
                    }
                }
            }
            Action::Write { path, content, mode, owner, group } => {
                if let Err(e) = host.write_root(path, content, *mode, owner, group) {
                    fail(&mut rep, &e, action.describe(), None, String::new());
                    return rep;
                }
            }
            Action::Run { argv } => {
                let mut on_output = |_: StreamKind, chunk: &[u8]| {
                    if let Some(l) = String::from_utf8_lossy(chunk).lines().rfind(|l| !l.trim().is_empty()) {
                        let l: String = l.chars().take(80).collect();
                        progress(step, &l);
                    }
                };
                let opts =
                    RunOptions { timeout: Some(ACTION_TIME_LIMIT), stdin: None, on_output: Some(&mut on_output) };
                match host.exec_root(argv, opts) {
                    Ok(out) if out.success() => {}
                    Ok(out) => {
                        let e = Error::runtime(show(argv), format!("exited with status {}", out.status));
                        fail(&mut rep, &e, show(argv), Some(out.status), out.tail(15));
                        return rep;
                    }
                    Err(e) => {
                        fail(&mut rep, &e, show(argv), None, String::new());
                        return rep;
                    }
                }
            }
        }
    }
    // Check again: the step must now be satisfied.
    progress(step, "verifying");
    match (step.plan)(&mut Ctx { host: &mut *host, facts, wanted }) {
        Ok(after) if after.is_unchanged() => {
            rep.status = Status::Changed;
        }
        Ok(after) if step.id == "power-mode" => {
            rep.status = Status::Changed;
            rep.note = Some(format!(
                "the power mode takes effect after a reboot: reboot, then rerun provision to re-check ({})",
                after.reason.join("; ")
            ));
        }
        Ok(after) => {
            let e = Error::runtime(step.id, "the step did not take effect");
            fail(
                &mut rep,
                &e,
                after.actions.iter().map(Action::describe).collect::<Vec<_>>().join("; "),
                None,
                after.reason.join("; "),
            );
        }
        Err(e) => fail(&mut rep, &e, "verify".into(), None, String::new()),
    }
    rep
}

/// Readable lines of a step report.
pub fn report_text(r: &StepReport, diff: bool) -> String {
    let mut s = format!("{}: {:<16} {}", r.host, r.step, r.status);
    if let Some(m) = r.expected_minutes.filter(|&m| m > 0 && r.status == Status::WouldChange) {
        s += &format!(" (expected ~{m} min)");
    }
    if let Some(n) = &r.note {
        s += &format!(" ({n})");
    }
    if matches!(r.status, Status::WouldChange | Status::Changed) {
        for why in &r.reason {
            s += &format!("\n    why: {why}");
        }
        for c in &r.commands {
            s += &format!("\n    $ {c}");
        }
        if diff {
            for d in &r.diffs {
                s += &format!("\n{}", d.diff.trim_end());
            }
        }
    }
    if let Some(f) = &r.failure {
        if !f.command.is_empty() {
            s += &format!("\n    command: {}", f.command);
        }
        s += &format!("\n    error: {}", f.message);
        if let Some(st) = f.exit_status {
            s += &format!("\n    exit status: {st}");
        }
        if let Some(h) = &f.hint {
            s += &format!("\n    hint: {h}");
        }
        if !f.output_tail.is_empty() {
            s += "\n    output (tail):";
            for l in f.output_tail.lines() {
                s += &format!("\n      {l}");
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wanted() -> Wanted {
        Wanted {
            hostname: Some("pk-jetson".into()),
            authorize_keys: vec![],
            power_mode: "15W".into(),
            swap_mib: 4096,
            link_interface: "eth0".into(),
            link_address: "192.168.100.2/24".into(),
            pepper_ip: "192.168.100.1".into(),
            naoqi_version: "2.9".into(),
            naoqi_user: "nao".into(),
            provision: Default::default(),
            naoqi_password: Some("pepper-s3cret-pw".into()),
        }
    }

    #[test]
    fn the_wishes_show_no_password() {
        let shown = format!("{:?}", wanted());
        assert!(!shown.contains("pepper-s3cret-pw") && shown.contains("naoqi_password: Some(********)"), "{shown}");
    }

    #[test]
    fn strings_that_would_break_their_file_are_refused() {
        assert!(wanted().validate().is_ok());
        type Spoil = fn(&mut Wanted);
        let bad: [(&str, Spoil); 9] = [
            ("--link-interface", |w| w.link_interface = "eth0\n[ipv4]\nmethod=auto".into()),
            ("--hostname", |w| w.hostname = Some("host;rm".into())),
            ("--hostname", |w| w.hostname = Some("pk\n127.0.0.1 evil".into())),
            ("--link-address", |w| w.link_address = "192.168.1.300/24".into()),
            ("--pepper-ip", |w| w.pepper_ip = "192.168.100.1\nNAOQI_PORT=1".into()),
            ("--naoqi-version", |w| w.naoqi_version = "2.9\nX=1".into()),
            ("--naoqi-user", |w| w.naoqi_user = "nao\npassword=x".into()),
            ("PEPPER_KIT_NAOQI_PASSWORD", |w| w.naoqi_password = Some("pw\nuser=root".into())),
            ("--power-mode", |w| w.power_mode = "15W\n".into()),
        ];
        for (flag, spoil) in bad {
            let mut w = wanted();
            spoil(&mut w);
            let e = w.validate().expect_err(flag);
            assert!(e.to_string().contains(flag), "{flag}: {e}");
            assert_eq!(e.exit_code(), 2, "{flag}");
        }
    }
}
