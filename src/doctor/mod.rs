//! `pepper-kit doctor`: one pass over a running kit, end to end, saying what is wrong in plain
//! words. Each [`Check`] passes, fails with the fix, or is skipped with why. The evaluation of
//! each check is a pure function of what was read ([`judge`]); reading the device is separate
//! ([`gather`], over any [`crate::remote::Target`]), and so is measuring ROS topic rates from
//! the host ([`rates`]). Checks that need another to pass (the status file needs the service,
//! the topics need the master) are skipped when it fails, so one fault is named once.

pub mod gather;
pub mod judge;
pub mod status;

use serde::Serialize;

/// What one check found.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "outcome", rename_all = "lowercase")]
pub enum Outcome {
    Pass,
    /// Something is wrong: `why` in plain words, `fix` what to do.
    Fail {
        why: String,
        fix: String,
    },
    /// The check could not run here, and `why`.
    Skip {
        why: String,
    },
}

impl Outcome {
    pub fn fail(why: impl Into<String>, fix: impl Into<String>) -> Outcome {
        Outcome::Fail { why: why.into(), fix: fix.into() }
    }

    pub fn skip(why: impl Into<String>) -> Outcome {
        Outcome::Skip { why: why.into() }
    }

    pub fn is_fail(&self) -> bool {
        matches!(self, Outcome::Fail { .. })
    }

    pub fn is_pass(&self) -> bool {
        matches!(self, Outcome::Pass)
    }
}

/// One check of the kit: its name (stable, for CI), the outcome and what was seen.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Check {
    pub name: &'static str,
    #[serde(flatten)]
    pub outcome: Outcome,
    /// What was read or measured, and what the check does and does not verify.
    pub detail: String,
}

impl Check {
    pub fn new(name: &'static str, outcome: Outcome, detail: impl Into<String>) -> Check {
        Check { name, outcome, detail: detail.into() }
    }

    /// One readable line (and the why and fix below it).
    pub fn to_text(&self) -> String {
        let mut s = match &self.outcome {
            Outcome::Pass => format!("pass  {:<18} {}", self.name, self.detail),
            Outcome::Fail { why, .. } => format!("FAIL  {:<18} {why}", self.name),
            Outcome::Skip { why } => format!("skip  {:<18} {why}", self.name),
        };
        if let Outcome::Fail { fix, .. } = &self.outcome {
            if !self.detail.is_empty() {
                s += &format!("\n      {:<18} seen: {}", "", self.detail);
            }
            s += &format!("\n      {:<18} fix:  {fix}", "");
        }
        s
    }
}

/// The names of every check, in the order they run.
pub const CHECKS: [&str; 16] = [
    "ssh",
    "l4t",
    "qspi-firmware",
    "power-mode",
    "throttling",
    "camera-link",
    "udev-rules",
    "realsense-versions",
    "naoqi",
    "engine",
    "runtime-service",
    "status-file",
    "calibration",
    "ros-master",
    "joint-states",
    "camera-topics",
];

/// Counts of a report.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Summary {
    pub passed: usize,
    pub failed: usize,
    pub skipped: usize,
}

pub fn summarise(checks: &[Check]) -> Summary {
    let mut s = Summary::default();
    for c in checks {
        match c.outcome {
            Outcome::Pass => s.passed += 1,
            Outcome::Fail { .. } => s.failed += 1,
            Outcome::Skip { .. } => s.skipped += 1,
        }
    }
    s
}
