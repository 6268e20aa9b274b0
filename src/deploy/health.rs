//! Judging a release's health from one probe of the device: the unit's state
//! (`systemctl is-active`), the device's clock and the runtime's status file. Pure: the
//! polling and its timeout are [`super::device`]'s.

use serde::Serialize;

use crate::ros::status_file::StatusFile;

/// What one probe of the device saw.
#[derive(Clone, Debug)]
pub struct Probe {
    /// `systemctl is-active`: active, activating, failed, inactive, ...
    pub unit_state: String,
    /// The device's clock, Unix seconds.
    pub device_now: f64,
    /// The status file; `Err` with the reason when missing or unreadable.
    pub status: Result<StatusFile, String>,
}

/// What is expected of a healthy runtime.
#[derive(Clone, Copy, Debug)]
pub struct Expectation {
    /// `processed_hz` at least this.
    pub min_rate: f64,
    /// The status file rewritten within this many seconds.
    pub max_age_s: f64,
    /// The service was (re)started at this device time: an older process's status is not its.
    pub since_unix: f64,
}

/// The verdict of one probe.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "verdict", content = "reason", rename_all = "lowercase")]
pub enum Verdict {
    Healthy,
    /// Not (yet) healthy: keep polling until the timeout; the reason says why.
    Waiting(String),
    /// Unhealthy for good: the service failed.
    Failed(String),
}

/// The verdict of `p` against `e`.
pub fn judge(p: &Probe, e: &Expectation) -> Verdict {
    match p.unit_state.as_str() {
        "active" => {}
        "failed" => {
            // Only the error of a runtime started by this restart, not an older one's.
            let why = p
                .status
                .as_ref()
                .ok()
                .filter(|s| s.started_unix + 1.0 >= e.since_unix)
                .and_then(|s| s.last_error.clone());
            return Verdict::Failed(match why {
                Some(err) => format!("the service failed; the runtime's last error: {err}"),
                None => "the service failed".to_string(),
            });
        }
        other => return Verdict::Waiting(format!("the service is {other}")),
    }
    let s = match &p.status {
        Ok(s) => s,
        Err(why) => return Verdict::Waiting(why.clone()),
    };
    let error = s.last_error.as_ref().map(|e| format!("; the runtime's last error: {e}")).unwrap_or_default();
    if s.started_unix + 1.0 < e.since_unix {
        return Verdict::Waiting(format!(
            "the status file is from a runtime started before the restart (pid {})",
            s.pid
        ));
    }
    let age = p.device_now - s.updated_unix;
    if age > e.max_age_s {
        return Verdict::Waiting(format!(
            "the status file is stale: last updated {age:.1} s ago (more than {} s){error}",
            e.max_age_s
        ));
    }
    if s.processed_hz < e.min_rate {
        return Verdict::Waiting(format!(
            "processing {:.2} Hz (input {:.2} Hz), below the expected {} Hz{error}",
            s.processed_hz, s.input_hz, e.min_rate
        ));
    }
    Verdict::Healthy
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(processed_hz: f64, updated_unix: f64, last_error: Option<&str>) -> StatusFile {
        StatusFile {
            version: "0.1.0".into(),
            pid: 42,
            started_unix: 1000.0,
            updated_unix,
            input_hz: 30.0,
            processed_hz,
            frames_in: 300,
            frames_processed: 100,
            drops: 200,
            people: 1,
            provider: "CPU".into(),
            last_error: last_error.map(String::from),
        }
    }

    fn probe(state: &str, now: f64, s: Option<StatusFile>) -> Probe {
        Probe { unit_state: state.into(), device_now: now, status: s.ok_or_else(|| "no status file yet".to_string()) }
    }

    const E: Expectation = Expectation { min_rate: 2.0, max_age_s: 3.0, since_unix: 999.0 };

    #[test]
    fn healthy_needs_an_active_unit_a_fresh_file_and_the_rate() {
        assert_eq!(judge(&probe("active", 1010.0, Some(status(5.0, 1009.5, None))), &E), Verdict::Healthy);
        // Exactly the rate is enough; a hair less is not.
        assert_eq!(judge(&probe("active", 1010.0, Some(status(2.0, 1009.5, None))), &E), Verdict::Healthy);
        assert_eq!(
            judge(&probe("active", 1010.0, Some(status(1.99, 1009.5, Some("camera stopped")))), &E),
            Verdict::Waiting(
                "processing 1.99 Hz (input 30.00 Hz), below the expected 2 Hz; the runtime's last error: camera stopped"
                    .into()
            )
        );
        // 3.5 s old with 3 s allowed.
        assert_eq!(
            judge(&probe("active", 1013.0, Some(status(5.0, 1009.5, None))), &E),
            Verdict::Waiting("the status file is stale: last updated 3.5 s ago (more than 3 s)".into())
        );
        assert_eq!(judge(&probe("active", 1010.0, None), &E), Verdict::Waiting("no status file yet".into()));
        assert_eq!(judge(&probe("activating", 1010.0, None), &E), Verdict::Waiting("the service is activating".into()));
        // A process started long before the restart is the old one.
        let old = Expectation { since_unix: 1005.0, ..E };
        assert!(matches!(judge(&probe("active", 1010.0, Some(status(5.0, 1009.5, None))), &old), Verdict::Waiting(_)));
    }

    #[test]
    fn a_failed_unit_is_final_and_says_the_runtime_s_error() {
        assert_eq!(
            judge(&probe("failed", 1010.0, Some(status(0.0, 1001.0, Some("model.onnx: not a model")))), &E),
            Verdict::Failed("the service failed; the runtime's last error: model.onnx: not a model".into())
        );
        assert_eq!(judge(&probe("failed", 1010.0, None), &E), Verdict::Failed("the service failed".into()));
        // The error of a runtime from before the restart is not this one's.
        let later = Expectation { since_unix: 1005.0, ..E };
        assert_eq!(
            judge(&probe("failed", 1010.0, Some(status(0.0, 1001.0, Some("old")))), &later),
            Verdict::Failed("the service failed".into())
        );
    }
}
