//! The runtime's status file (`/run/pepper-kit/status.json`, the shared format of the common
//! brief): what `pepper-kit run` rewrites about once a second, read here by `doctor` and
//! `battery measure --under-load`.

/// Where `pepper-kit run` keeps its status on the Jetson.
pub const STATUS_PATH: &str = "/run/pepper-kit/status.json";

/// The runtime's unit.
pub const SERVICE: &str = "pepper-kit.service";

/// The file is rewritten about once a second: older than this, the runtime is hung or gone.
pub const STALE_AFTER_S: f64 = 5.0;

/// The camera's rate (realsense2_camera at 1280x720, 30 fps: hardware-facts.md).
pub const CAMERA_HZ: f64 = 30.0;

/// The least processed rate that counts as keeping up with the camera: 25 Hz, a sixth below its
/// 30 Hz (the rates are over a few seconds, so a short hiccup does not drop below it).
pub const MIN_PROCESSED_HZ: f64 = 25.0;

/// `status.json` as the runtime writes it (one definition, the writer's).
pub use crate::ros::status_file::StatusFile as RuntimeStatus;

/// Parses the status file; the error says what is wrong with it.
pub fn parse(text: &str) -> Result<RuntimeStatus, String> {
    let s: RuntimeStatus = serde_json::from_str(text).map_err(|e| format!("not the runtime's status JSON: {e}"))?;
    if !(s.updated_unix.is_finite() && s.processed_hz.is_finite() && s.input_hz.is_finite()) {
        return Err("its times or rates are not numbers".into());
    }
    Ok(s)
}

/// Seconds since the status was written, by the device's clock `now_unix`.
pub fn age_s(s: &RuntimeStatus, now_unix: f64) -> f64 {
    now_unix - s.updated_unix
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) const SAMPLE: &str = r#"{"version": "0.1.0", "pid": 123, "started_unix": 1000.0, "updated_unix": 1100.5,
        "input_hz": 30.0, "processed_hz": 29.5, "frames_in": 3000, "frames_processed": 2950, "drops": 50,
        "people": 2, "provider": "TensorRT", "last_error": null}"#;

    #[test]
    fn the_shared_format_is_read() {
        let s = parse(SAMPLE).unwrap();
        assert_eq!((s.pid, s.people, s.provider.as_str(), s.last_error.clone()), (123, 2, "TensorRT", None));
        assert_eq!(age_s(&s, 1103.0), 2.5);
        assert!(parse("{}").unwrap_err().contains("missing field"));
        assert!(parse("not json").is_err());
        assert!(parse(&SAMPLE.replace("29.5", "\"fast\"")).is_err(), "a rate that is not a number");
    }
}
