//! `battery measure --under-load`: the power is only the runtime's when the runtime was
//! running and processing all through the sampling. The runtime's status file
//! ([`crate::doctor::status`]) is read before and after; this module judges the two readings.

use serde::Serialize;

use crate::doctor::status::{self, RuntimeStatus, SERVICE, STALE_AFTER_S, STATUS_PATH};

/// What the runtime did while the power was sampled.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Load {
    pub provider: String,
    /// The runtime's own rate (its `processed_hz`), before and after.
    pub processed_hz_before: f64,
    pub processed_hz_after: f64,
    /// Frames processed between the two readings, over the seconds between them: the rate
    /// counted a second way.
    pub frames: u64,
    pub seconds: f64,
    pub counted_hz: f64,
    pub people_after: u32,
}

/// The fix when the runtime is not running.
pub fn start_hint() -> String {
    format!(
        "start the runtime (`sudo systemctl start {SERVICE}`, camera connected) and wait until \
         `pepper-kit doctor` passes status-file, then measure again; or drop --under-load"
    )
}

/// One reading of the status file is fresh (by the device's clock `now_unix`).
pub fn fresh(text: Option<&str>, now_unix: f64) -> Result<RuntimeStatus, String> {
    let text = text.ok_or_else(|| format!("{STATUS_PATH} is missing: the runtime is not running"))?;
    let s = status::parse(text).map_err(|e| format!("{STATUS_PATH}: {e}"))?;
    let age = status::age_s(&s, now_unix);
    if age > STALE_AFTER_S {
        return Err(format!("{STATUS_PATH} was last written {age:.0} s ago: the runtime is not running"));
    }
    Ok(s)
}

/// The load between `before` and `after`: the same runtime (pid), and frames processed.
pub fn between(before: &RuntimeStatus, after: &RuntimeStatus) -> Result<Load, String> {
    if before.pid != after.pid || after.started_unix != before.started_unix {
        return Err(format!("the runtime restarted during the sampling (pid {} then {})", before.pid, after.pid));
    }
    let seconds = after.updated_unix - before.updated_unix;
    let frames = after.frames_processed.saturating_sub(before.frames_processed);
    if seconds <= 0.0 || frames == 0 {
        return Err(format!("the runtime processed no frame during the sampling ({frames} in {seconds:.1} s)"));
    }
    Ok(Load {
        provider: after.provider.clone(),
        processed_hz_before: before.processed_hz,
        processed_hz_after: after.processed_hz,
        frames,
        seconds,
        counted_hz: frames as f64 / seconds,
        people_after: after.people,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(pid: u32, updated: f64, frames: u64) -> RuntimeStatus {
        RuntimeStatus {
            version: "0.1.0".into(),
            pid,
            started_unix: 100.0,
            updated_unix: updated,
            input_hz: 30.0,
            processed_hz: 29.0,
            frames_in: frames,
            frames_processed: frames,
            drops: 0,
            people: 1,
            provider: "TensorRT".into(),
            last_error: None,
        }
    }

    #[test]
    fn the_load_is_counted_from_the_frames_between_the_readings() {
        // 580 frames in 20 s: 29 Hz, by hand.
        let l = between(&status(7, 1000.0, 1000), &status(7, 1020.0, 1580)).unwrap();
        assert_eq!((l.frames, l.seconds, l.counted_hz), (580, 20.0, 29.0));
        assert!(between(&status(7, 1000.0, 1000), &status(7, 1020.0, 1000)).unwrap_err().contains("no frame"));
        assert!(between(&status(7, 1000.0, 1000), &status(8, 1020.0, 1580)).unwrap_err().contains("restarted"));
        let text = serde_json::to_string(&status(7, 1000.0, 1)).unwrap();
        assert!(fresh(Some(&text), 1004.0).is_ok());
        assert!(fresh(Some(&text), 1006.0).unwrap_err().contains("last written 6 s ago"));
        assert!(fresh(None, 1.0).unwrap_err().contains("missing"));
    }
}
