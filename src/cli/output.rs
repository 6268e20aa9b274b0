//! Where results go: JSON lines on stdout with `--json`, readable text otherwise; errors on
//! stderr (and, with `--json`, also as a JSON object on stdout for CI).

use std::io::Write;

use serde::Serialize;

use crate::error::Error;

/// The output mode of a command.
#[derive(Clone, Copy, Debug)]
pub struct Output {
    pub json: bool,
}

impl Output {
    pub fn new(json: bool) -> Self {
        Output { json }
    }

    /// Prints one JSON line (in JSON mode).
    pub fn record<T: Serialize>(&self, value: &T) {
        if self.json {
            let line = serde_json::to_string(value).expect("results serialise");
            let mut stdout = std::io::stdout().lock();
            let _ = writeln!(stdout, "{line}");
            let _ = stdout.flush();
        }
    }

    /// Prints human text (in text mode).
    pub fn text(&self, text: impl AsRef<str>) {
        if !self.json {
            let mut stdout = std::io::stdout().lock();
            let _ = writeln!(stdout, "{}", text.as_ref());
        }
    }

    /// Reports an error on stderr, and on stdout as JSON in JSON mode.
    pub fn error(&self, e: &Error) {
        eprintln!("error: {e}");
        if let Some(h) = e.hint() {
            eprintln!("hint: {h}");
        }
        if self.json {
            self.record(&serde_json::json!({"error": e.to_string(), "hint": e.hint(), "exit_code": e.exit_code()}));
        }
    }
}

/// Writes `text` to `path` whole ([`crate::atomic::write`]): an interrupted run leaves no
/// half-written file.
#[cfg(feature = "host")]
pub fn write_text_atomic(path: &std::path::Path, text: &str) -> crate::error::Result<()> {
    crate::atomic::write(path, text.as_bytes()).map_err(|(at, e)| Error::io(at, e))
}
