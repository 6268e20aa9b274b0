//! Becoming root on a target. [`Host::connect`] finds out once: already root (uid 0), sudo
//! without a password (`sudo -n true` succeeds), or sudo with a password. The password comes
//! from `PEPPER_KIT_SUDO_PASSWORD`, else `PEPPER_KIT_SSH_PASSWORD`, else a prompt on the
//! terminal; it is fed to `sudo -S` on stdin (never on a command line, so never visible in
//! `ps`), and scrubbed from any output pepper-kit reports.

use super::secret::Secret;
use super::{CommandOutput, DEFAULT_TIMEOUT, RunOptions, StreamKind, Target, quote_argv};
use crate::error::{Error, Result};

/// How root commands run on a target.
#[derive(Clone)]
pub enum Privilege {
    Root,
    SudoNoPassword,
    SudoPassword(Secret),
}

impl std::fmt::Debug for Privilege {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Privilege::Root => "root",
            Privilege::SudoNoPassword => "sudo (no password)",
            Privilege::SudoPassword(_) => "sudo (password)",
        })
    }
}

/// A target, the login user and how to become root there.
pub struct Host {
    pub target: Box<dyn Target>,
    pub privilege: Privilege,
    pub user: String,
    pub home: String,
}

/// Where the sudo password comes from when one is needed.
pub fn sudo_password_from_env() -> Option<Secret> {
    std::env::var("PEPPER_KIT_SUDO_PASSWORD")
        .ok()
        .or_else(|| std::env::var("PEPPER_KIT_SSH_PASSWORD").ok())
        .map(Secret::from)
}

impl Host {
    /// Finds the login user and how to become root; a sudo password, when one is needed, is
    /// taken from the environment ([`sudo_password_from_env`]) or a terminal prompt.
    pub fn new(target: Box<dyn Target>) -> Result<Host> {
        Host::with_sudo_password(target, sudo_password_from_env())
    }

    /// As [`Host::new`], with the sudo password given (or prompted for when `None`).
    pub fn with_sudo_password(mut target: Box<dyn Target>, password: Option<Secret>) -> Result<Host> {
        let who = target.name();
        let id = target.run(&["id", "-un"])?;
        let uid = target.run(&["id", "-u"])?;
        if !id.success() || !uid.success() {
            return Err(Error::runtime(&who, format!("`id` failed: {}", id.tail(3))));
        }
        let user = id.stdout_str();
        let home = target.run(&["sh", "-c", "printf %s \"$HOME\""])?.stdout_str();
        let privilege = if uid.stdout_str() == "0" {
            Privilege::Root
        } else if target.run(&["sudo", "-n", "true"]).map(|o| o.success()).unwrap_or(false) {
            Privilege::SudoNoPassword
        } else {
            let pw = match password {
                Some(pw) => pw,
                None if std::io::IsTerminal::is_terminal(&std::io::stdin()) => {
                    rpassword::prompt_password(format!("[sudo] password for {user} on {who}: "))
                        .map(Secret::from)
                        .map_err(|e| Error::runtime("password prompt", e.to_string()))?
                }
                None => {
                    return Err(Error::runtime(&who, format!("{user} needs a password for sudo"))
                        .with_hint("set PEPPER_KIT_SUDO_PASSWORD (or run interactively to be prompted)"));
                }
            };
            let check = target.exec(
                &sudo_argv(&["true".to_string()], true),
                RunOptions {
                    stdin: Some(format!("{}\n", pw.expose()).as_bytes()),
                    ..RunOptions::timeout(DEFAULT_TIMEOUT)
                },
            )?;
            if !check.success() {
                return Err(Error::runtime(&who, format!("sudo refused the password of {user}"))
                    .with_hint("check PEPPER_KIT_SUDO_PASSWORD, and that the user may use sudo"));
            }
            Privilege::SudoPassword(pw)
        };
        Ok(Host { target, privilege, user, home })
    }

    pub fn name(&self) -> String {
        self.target.name()
    }

    /// Runs `argv` as root.
    pub fn exec_root(&mut self, argv: &[String], opts: RunOptions<'_>) -> Result<CommandOutput> {
        match &self.privilege {
            Privilege::Root => self.target.exec(argv, opts),
            Privilege::SudoNoPassword => self.target.exec(&sudo_argv(argv, false), opts),
            Privilege::SudoPassword(pw) => {
                let pw = pw.clone();
                let mut stdin = format!("{}\n", pw.expose()).into_bytes();
                if let Some(extra) = opts.stdin {
                    stdin.extend_from_slice(extra);
                }
                let opts = RunOptions {
                    timeout: opts.timeout,
                    stdin: Some(&stdin),
                    on_output: opts.on_output.map(|f| f as &mut dyn FnMut(StreamKind, &[u8])),
                };
                let mut out = self.target.exec(&sudo_argv(argv, true), opts)?;
                out.stdout = scrub(&out.stdout, pw.expose());
                out.stderr = scrub(&out.stderr, pw.expose());
                Ok(out)
            }
        }
    }

    /// Runs `argv` as root with the default timeout.
    pub fn run_root(&mut self, argv: &[&str]) -> Result<CommandOutput> {
        let argv: Vec<String> = argv.iter().map(|s| s.to_string()).collect();
        self.exec_root(&argv, RunOptions::timeout(DEFAULT_TIMEOUT))
    }

    /// Runs `argv` as the login user.
    pub fn run(&mut self, argv: &[&str]) -> Result<CommandOutput> {
        self.target.run(argv)
    }

    /// Points the symbolic link `link` at `target` as root in one rename(2): a new link under a
    /// temporary name beside it, then `mv -T` over the old one, so that a reader never finds
    /// the link missing and an interruption leaves the old one (or the new one) in place.
    pub fn replace_symlink(&mut self, link: &str, target: &str) -> Result<()> {
        let tmp = format!("{link}.new-{}", std::process::id());
        for argv in [["ln", "-sfn", "--", target, &tmp], ["mv", "-Tf", "--", &tmp, link]] {
            let out = self.run_root(&argv)?;
            if !out.success() {
                return Err(Error::runtime(
                    format!("pointing {link} at {target} on {}", self.name()),
                    format!("`{}` failed: {}", argv.join(" "), out.tail(3)),
                ));
            }
        }
        Ok(())
    }

    /// Reads a file that may be readable by root only; `None` when it does not exist.
    pub fn read_root(&mut self, path: &str) -> Result<Option<Vec<u8>>> {
        if matches!(self.privilege, Privilege::Root) {
            return self.target.download(path);
        }
        let test = self.run_root(&["test", "-e", path])?;
        if !test.success() {
            return Ok(None);
        }
        let out = self.run_root(&["cat", "--", path])?;
        if !out.success() {
            return Err(Error::runtime(format!("reading {path} on {}", self.name()), out.tail(3)));
        }
        Ok(Some(out.stdout))
    }

    /// Writes a file as root with an exact mode and owner: uploaded to a private temporary
    /// file first (mode 0600), then moved into place by `install`, so a secret is never
    /// readable by others, not even while it is copied.
    pub fn write_root(&mut self, path: &str, data: &[u8], mode: u32, owner: &str, group: &str) -> Result<()> {
        let tmp = format!("/tmp/.pepper-kit-{}-{}", std::process::id(), unique());
        self.target.upload(data, &tmp, 0o600)?;
        let mode_s = format!("{mode:04o}");
        let out = self.run_root(&["install", "-D", "-m", &mode_s, "-o", owner, "-g", group, "--", &tmp, path]);
        let _ = self.target.run(&["rm", "-f", "--", &tmp]);
        let out = out?;
        if !out.success() {
            return Err(Error::runtime(format!("writing {path} on {}", self.name()), out.tail(5)));
        }
        Ok(())
    }
}

fn unique() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    let t =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0);
    t ^ N.fetch_add(1, Ordering::Relaxed)
}

/// `sudo` in front of `argv`: non-interactive, or reading the password from stdin with an
/// empty prompt.
pub fn sudo_argv(argv: &[String], with_password: bool) -> Vec<String> {
    // -k: never use cached credentials, so the password line is always read by sudo itself
    // and never passed on to the command's stdin.
    let mut v: Vec<String> = if with_password {
        vec!["sudo".into(), "-k".into(), "-S".into(), "-p".into(), String::new()]
    } else {
        vec!["sudo".into(), "-n".into()]
    };
    v.push("--".into());
    v.extend(argv.iter().cloned());
    v
}

/// Removes every occurrence of `secret` from `bytes`.
pub fn scrub(bytes: &[u8], secret: &str) -> Vec<u8> {
    if secret.is_empty() {
        return bytes.to_vec();
    }
    let text = String::from_utf8_lossy(bytes);
    text.replace(secret, "********").into_bytes()
}

/// A callback that prints nothing: for commands whose output is only kept.
pub fn quiet(_: StreamKind, _: &[u8]) {}

/// For messages: the command as it would be typed, without any secret (secrets never go on
/// command lines in the first place).
pub fn show(argv: &[String]) -> String {
    quote_argv(argv)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sudo_argv_never_carries_the_password() {
        let v = sudo_argv(&["apt-get".into(), "install".into()], true);
        assert_eq!(v, ["sudo", "-k", "-S", "-p", "", "--", "apt-get", "install"]);
        assert_eq!(scrub(b"x hunter2 y", "hunter2"), b"x ******** y");
        let p = Privilege::SudoPassword("hunter2".into());
        assert_eq!(format!("{p:?}"), "sudo (password)");
    }
}
