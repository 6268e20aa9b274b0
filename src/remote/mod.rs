//! Targets: where remote commands run. One [`Target`] trait, used by every command that acts
//! on a Jetson (provision, facts, and later model, deploy, battery, calibrate): run a command
//! given as an argument list (quoted for the remote shell by `shell-words`, never a shell
//! string with user data spliced in), stream its output, get its exit status, with a timeout;
//! upload and download files (SFTP over SSH).
//!
//! - [`LocalTarget`]: this machine (a technician running pepper-kit on the Jetson itself);
//! - [`ssh::SshTarget`]: a host over SSH (`ssh2`), with host-key checking against known_hosts;
//! - [`sudo::Host`]: a target plus the way to become root on it (already root, passwordless
//!   sudo, or sudo with a password fed on stdin, never on a command line).

pub mod facts;
pub mod secret;
pub mod ssh;
pub mod sudo;

use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::error::{Error, Result};

/// Which output stream a chunk came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StreamKind {
    Stdout,
    Stderr,
}

/// Receives each chunk of a command's output as it arrives.
pub type OutputSink<'a> = &'a mut dyn FnMut(StreamKind, &[u8]);

/// How to run one command.
#[derive(Default)]
pub struct RunOptions<'a> {
    /// Kill the command (and report a timeout) after this long.
    pub timeout: Option<Duration>,
    /// Bytes written to the command's stdin (then stdin is closed).
    pub stdin: Option<&'a [u8]>,
    /// Called with every chunk of output as it arrives.
    pub on_output: Option<OutputSink<'a>>,
}

impl RunOptions<'_> {
    pub fn timeout(t: Duration) -> Self {
        RunOptions { timeout: Some(t), ..Default::default() }
    }
}

/// The result of a finished command.
#[derive(Clone, Debug, Default)]
pub struct CommandOutput {
    /// The exit status (128 + N when killed by signal N).
    pub status: i32,
    pub stdout: Vec<u8>,
    pub stderr: Vec<u8>,
}

impl CommandOutput {
    pub fn success(&self) -> bool {
        self.status == 0
    }

    /// Stdout as text, trimmed.
    pub fn stdout_str(&self) -> String {
        String::from_utf8_lossy(&self.stdout).trim().to_string()
    }

    /// The last `n` lines of stdout and stderr, for failure reports.
    pub fn tail(&self, n: usize) -> String {
        let mut lines: Vec<String> = Vec::new();
        for (label, bytes) in [("stdout", &self.stdout), ("stderr", &self.stderr)] {
            let text = String::from_utf8_lossy(bytes);
            let all: Vec<&str> = text.lines().collect();
            let start = all.len().saturating_sub(n);
            lines.extend(all[start..].iter().map(|l| format!("{label}: {l}")));
        }
        lines.join("\n")
    }
}

/// Where commands run: this machine or a host over SSH.
pub trait Target: Send {
    /// A name for messages: `user@host:port` or `local`.
    fn name(&self) -> String;

    /// Runs `argv` (argv[0] looked up on the target's PATH) and waits for it.
    fn exec(&mut self, argv: &[String], opts: RunOptions<'_>) -> Result<CommandOutput>;

    /// Writes `data` to `path` on the target with permissions `mode`, replacing it.
    fn upload(&mut self, data: &[u8], path: &str, mode: u32) -> Result<()>;

    /// As [`Target::upload`], calling `progress` with the bytes written so far; when it returns
    /// `false` the upload stops with an error (the file is left partial).
    fn upload_progress(
        &mut self,
        data: &[u8],
        path: &str,
        mode: u32,
        progress: &mut dyn FnMut(u64) -> bool,
    ) -> Result<()> {
        self.upload(data, path, mode)?;
        progress(data.len() as u64);
        Ok(())
    }

    /// Reads `path` on the target; `None` when it does not exist.
    fn download(&mut self, path: &str) -> Result<Option<Vec<u8>>>;

    /// Runs `argv` with a default timeout and no streaming.
    fn run(&mut self, argv: &[&str]) -> Result<CommandOutput> {
        let argv: Vec<String> = argv.iter().map(|s| s.to_string()).collect();
        self.exec(&argv, RunOptions::timeout(DEFAULT_TIMEOUT))
    }

    /// Reads a text file on the target; `None` when it does not exist.
    fn read_text(&mut self, path: &str) -> Result<Option<String>> {
        Ok(self.download(path)?.map(|b| String::from_utf8_lossy(&b).into_owned()))
    }
}

/// A named target of the settings file (`[targets.NAME]`), so a technician names the robot
/// once: `pepper-kit provision --host NAME`. Command-line flags override these.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TargetSettings {
    /// Address or name of the Jetson.
    pub host: String,
    pub port: Option<u16>,
    pub user: Option<String>,
    pub identity: Option<std::path::PathBuf>,
    pub known_hosts: Option<std::path::PathBuf>,
}

/// The timeout of short commands (facts, checks).
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(120);

/// The command line as the remote shell sees it, each argument quoted.
pub fn quote_argv(argv: &[String]) -> String {
    shell_words::join(argv)
}

/// This machine.
#[derive(Debug, Default)]
pub struct LocalTarget;

impl Target for LocalTarget {
    fn name(&self) -> String {
        "local".to_string()
    }

    fn exec(&mut self, argv: &[String], mut opts: RunOptions<'_>) -> Result<CommandOutput> {
        let Some((prog, args)) = argv.split_first() else {
            return Err(Error::usage("empty command"));
        };
        let what = format!("`{}`", quote_argv(argv));
        let mut child = Command::new(prog)
            .args(args)
            .stdin(if opts.stdin.is_some() { Stdio::piped() } else { Stdio::null() })
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| Error::runtime(&what, format!("cannot start: {e}")))?;
        if let (Some(data), Some(mut stdin)) = (opts.stdin, child.stdin.take()) {
            let data = data.to_vec();
            std::thread::spawn(move || {
                use std::io::Write;
                let _ = stdin.write_all(&data);
            });
        }
        let (tx, rx) = std::sync::mpsc::channel::<(StreamKind, Vec<u8>)>();
        let mut readers = Vec::new();
        for (kind, pipe) in [
            (StreamKind::Stdout, child.stdout.take().map(|p| Box::new(p) as Box<dyn Read + Send>)),
            (StreamKind::Stderr, child.stderr.take().map(|p| Box::new(p) as Box<dyn Read + Send>)),
        ] {
            let Some(mut pipe) = pipe else { continue };
            let tx = tx.clone();
            readers.push(std::thread::spawn(move || {
                let mut buf = [0u8; 8192];
                while let Ok(n) = pipe.read(&mut buf) {
                    if n == 0 || tx.send((kind, buf[..n].to_vec())).is_err() {
                        break;
                    }
                }
            }));
        }
        drop(tx);
        let deadline = opts.timeout.map(|t| Instant::now() + t);
        let mut out = CommandOutput::default();
        loop {
            match rx.recv_timeout(Duration::from_millis(50)) {
                Ok((kind, chunk)) => {
                    if let Some(cb) = opts.on_output.as_mut() {
                        cb(kind, &chunk);
                    }
                    match kind {
                        StreamKind::Stdout => out.stdout.extend_from_slice(&chunk),
                        StreamKind::Stderr => out.stderr.extend_from_slice(&chunk),
                    }
                }
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            }
            if deadline.is_some_and(|d| Instant::now() > d) {
                let _ = child.kill();
                let _ = child.wait();
                return Err(timeout_error(&what, opts.timeout.unwrap_or_default()));
            }
        }
        for r in readers {
            let _ = r.join();
        }
        let status = child.wait().map_err(|e| Error::runtime(&what, e.to_string()))?;
        use std::os::unix::process::ExitStatusExt;
        out.status = status.code().unwrap_or_else(|| 128 + status.signal().unwrap_or(0));
        Ok(out)
    }

    fn upload(&mut self, data: &[u8], path: &str, mode: u32) -> Result<()> {
        use std::os::unix::fs::PermissionsExt;
        let p = Path::new(path);
        // Create with the final mode so a secret is never readable by others, even briefly.
        let mut f = std::fs::OpenOptions::new();
        use std::os::unix::fs::OpenOptionsExt;
        f.write(true).create(true).truncate(true).mode(mode);
        let mut file = f.open(p).map_err(|e| Error::io(p, e))?;
        use std::io::Write;
        file.write_all(data).map_err(|e| Error::io(p, e))?;
        std::fs::set_permissions(p, std::fs::Permissions::from_mode(mode)).map_err(|e| Error::io(p, e))
    }

    fn download(&mut self, path: &str) -> Result<Option<Vec<u8>>> {
        match std::fs::read(path) {
            Ok(b) => Ok(Some(b)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(Error::io(path, e)),
        }
    }
}

pub(crate) fn timeout_error(what: &str, t: Duration) -> Error {
    Error::runtime(what, format!("timed out after {} s", t.as_secs_f64()))
        .with_hint("the command was stopped; rerun, or check the target is not overloaded")
}
