//! The runtime's status file (`/run/pepper-kit/status.json` on the robot, `run --status-file`):
//! the shared format `deploy` reads over SSH to judge a release healthy. It owns the format
//! ([`StatusFile`]), the rates over the last few seconds from the node's running totals
//! ([`SlidingRates`], pure) and the atomic write (a temporary name in the same folder, then
//! rename(2), so a reader never sees half a file).

use std::collections::VecDeque;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::node::Totals;
use crate::error::{Error, Result};

/// The status file, as `run` writes it about once a second and a last time on exit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StatusFile {
    /// The runtime's version (`pepper-kit --version`).
    pub version: String,
    pub pid: u32,
    pub started_unix: f64,
    pub updated_unix: f64,
    /// Colour frames received per second over the last few seconds.
    pub input_hz: f64,
    /// Frames processed (published) per second over the last few seconds.
    pub processed_hz: f64,
    pub frames_in: u64,
    pub frames_processed: u64,
    pub drops: u64,
    pub people: u32,
    /// The execution provider: `TensorRT`, `CUDA` or `CPU`.
    pub provider: String,
    /// What stopped the runtime, or keeps it from working; `null` when all is well.
    pub last_error: Option<String>,
}

/// The seconds over which the status file's rates are computed.
pub const RATE_WINDOW_S: f64 = 3.0;

/// Rates from running totals sampled at times: the change over the last `window_s` seconds.
#[derive(Clone, Debug)]
pub struct SlidingRates {
    window_s: f64,
    samples: VecDeque<(f64, Totals)>,
}

impl SlidingRates {
    pub fn new(window_s: f64) -> Self {
        SlidingRates { window_s, samples: VecDeque::new() }
    }

    /// Adds the totals at time `t` (seconds, increasing) and returns (input_hz, processed_hz)
    /// over the samples of the window ending at `t`; 0 until two samples are apart in time.
    pub fn add(&mut self, t: f64, totals: Totals) -> (f64, f64) {
        self.samples.push_back((t, totals));
        // Keep the newest sample at or before the window's start, so the span covers it.
        while self.samples.len() > 2 && self.samples[1].0 <= t - self.window_s {
            self.samples.pop_front();
        }
        let (t0, first) = self.samples[0];
        let dt = t - t0;
        if dt <= 0.0 {
            return (0.0, 0.0);
        }
        let rate = |now: u64, then: u64| now.saturating_sub(then) as f64 / dt;
        (rate(totals.frames_in, first.frames_in), rate(totals.frames_processed, first.frames_processed))
    }
}

/// The status of the runtime process: what stays the same between writes.
#[derive(Clone, Debug)]
pub struct StatusWriter {
    pub path: std::path::PathBuf,
    pub pid: u32,
    pub started_unix: f64,
    pub provider: String,
    rates: SlidingRates,
    /// The totals of the last write.
    last: Totals,
}

impl StatusWriter {
    pub fn new(path: &Path, provider: impl Into<String>) -> Self {
        StatusWriter {
            path: path.to_path_buf(),
            pid: std::process::id(),
            started_unix: unix_now(),
            provider: provider.into(),
            rates: SlidingRates::new(RATE_WINDOW_S),
            last: Totals::default(),
        }
    }

    /// The status at `now` (unix seconds) from the node's totals.
    pub fn status(&mut self, now: f64, totals: Totals, last_error: Option<String>) -> StatusFile {
        let (input_hz, processed_hz) = self.rates.add(now, totals);
        self.last = totals;
        StatusFile {
            version: env!("CARGO_PKG_VERSION").to_string(),
            pid: self.pid,
            started_unix: self.started_unix,
            updated_unix: now,
            input_hz,
            processed_hz,
            frames_in: totals.frames_in,
            frames_processed: totals.frames_processed,
            drops: totals.drops,
            people: totals.people,
            provider: self.provider.clone(),
            last_error,
        }
    }

    /// Writes the status of now.
    pub fn write(&mut self, totals: Totals, last_error: Option<String>) -> Result<()> {
        let s = self.status(unix_now(), totals, last_error);
        write_json_atomic(&self.path, &s)
    }

    /// The last write, on exit: the last totals stay, the rates are 0 (nothing runs any more).
    pub fn write_final(&mut self, last_error: Option<String>) -> Result<()> {
        let mut s = self.status(unix_now(), self.last, last_error);
        s.input_hz = 0.0;
        s.processed_hz = 0.0;
        write_json_atomic(&self.path, &s)
    }
}

/// Seconds since the Unix epoch.
pub fn unix_now() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

/// Writes `value` as JSON to a temporary name beside `path`, then renames it over `path`.
pub fn write_json_atomic<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_vec(value).map_err(|e| Error::runtime(path.display().to_string(), e.to_string()))?;
    crate::atomic::write(path, &text).map_err(|(at, e)| {
        let e = Error::io(&at, e);
        if at == path {
            e
        } else {
            e.with_hint("the status file's folder must exist and be writable (RuntimeDirectory= of the unit)")
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn totals(frames_in: u64, frames_processed: u64) -> Totals {
        Totals { frames_in, frames_processed, drops: frames_in - frames_processed, people: 2 }
    }

    #[test]
    fn rates_are_the_change_over_the_last_seconds() {
        let mut r = SlidingRates::new(3.0);
        assert_eq!(r.add(100.0, totals(0, 0)), (0.0, 0.0), "one sample has no rate");
        // 30 frames in and 10 processed each second.
        for i in 1..=10 {
            let (input, processed) = r.add(100.0 + i as f64, totals(30 * i, 10 * i));
            assert!((input - 30.0).abs() < 1e-9 && (processed - 10.0).abs() < 1e-9, "{i}: {input} {processed}");
        }
        // The camera stops; processing stops too: after the window the rates are 0, before it
        // they fall by hand arithmetic: over [108, 111], 300 - 240 = 60 frames in 3 s.
        assert_eq!(r.add(111.0, totals(300, 100)), (20.0, 20.0 / 3.0));
        r.add(112.0, totals(300, 100));
        r.add(113.0, totals(300, 100));
        assert_eq!(r.add(114.0, totals(300, 100)), (0.0, 0.0));
    }

    #[test]
    fn the_file_is_written_whole_and_readable_as_the_shared_format() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("status.json");
        let mut w = StatusWriter::new(&path, "CPU");
        w.write(totals(0, 0), None).unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
        w.write(totals(10, 4), None).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        // Every key of the shared format, with its JSON type.
        let keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        let mut want = vec![
            "version",
            "pid",
            "started_unix",
            "updated_unix",
            "input_hz",
            "processed_hz",
            "frames_in",
            "frames_processed",
            "drops",
            "people",
            "provider",
            "last_error",
        ];
        want.sort();
        let mut keys = keys;
        keys.sort();
        assert_eq!(keys, want);
        assert_eq!(v["pid"], std::process::id());
        assert!(v["last_error"].is_null());
        assert_eq!(v["frames_processed"], 4);
        assert!(v["processed_hz"].as_f64().unwrap() > 0.0);
        assert!(v["updated_unix"].as_f64().unwrap() >= v["started_unix"].as_f64().unwrap());
        // No temporary file stays behind.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        w.write_final(Some("stopped".into())).unwrap();
        let last: StatusFile = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        assert_eq!((last.processed_hz, last.last_error.as_deref()), (0.0, Some("stopped")));
        assert_eq!((last.frames_in, last.frames_processed), (10, 4), "the totals of the last write stay");
    }

    #[test]
    fn a_missing_folder_is_named() {
        let e = write_json_atomic(Path::new("/nonexistent-pk/status.json"), &1).unwrap_err();
        assert!(e.to_string().contains("/nonexistent-pk/.status.json"), "{e}");
        assert!(e.hint().unwrap().contains("RuntimeDirectory"));
    }
}
