//! One deploy at a time per Jetson: `flock` on `/opt/pepper-kit/.deploy.lock`, held by a small
//! process on the device that lives as long as this deploy's SSH connection (it watches the
//! connection's sshd process), so a deploy whose laptop crashed or whose network dropped frees
//! the lock within a second, with no stale lock to break by hand. The holder's description is
//! in `.deploy.lock.owner` for the message a second deploy gets.

use crate::error::{Error, Result};
use crate::remote::sudo::Host;

use super::layout::DEPLOY_LOCK;

/// The exit status of the lock script when another deploy holds the lock (EX_TEMPFAIL).
const HELD: i32 = 75;

/// Takes the lock or holds the fd in a watcher until `conn` (this connection's sshd) exits
/// (its `sleep` without the fd, so the lock dies with the watcher). Prints the watcher's PID. `$1` lock file, `$2` the holder's description, `$3` the pid.
const TAKE: &str = r#"lock="$1"; who="$2"; conn="$3"
exec 9>>"$lock" || exit 2
if ! flock -n 9; then cat -- "$lock.owner" 2>/dev/null; exit 75; fi
printf '%s\n' "$who" > "$lock.owner"
( while kill -0 "$conn" 2>/dev/null; do sleep 1 9>&-; done ) >/dev/null 2>&1 </dev/null &
echo "$!""#;

/// Ends the watcher and waits until it is gone (the kernel drops the lock with its last fd).
const GIVE: &str = r#"kill "$1" 2>/dev/null; while kill -0 "$1" 2>/dev/null; do sleep 0.05; done; rm -f -- "$2.owner""#;

/// A held lock; [`DeployLock::release`] gives it back (closing the connection does too).
pub struct DeployLock {
    watcher: String,
}

impl DeployLock {
    /// Takes the device's deploy lock for `who` (shown to anyone who finds it held).
    pub fn take(host: &mut Host, who: &str) -> Result<Self> {
        // The login shell's parent is this connection's sshd (the same for every command of
        // the connection); under sudo it would be sudo, so it is asked without.
        let conn = host.run(&["sh", "-c", "echo \"$PPID\""])?.stdout_str();
        if conn.is_empty() || !conn.chars().all(|c| c.is_ascii_digit()) {
            return Err(Error::runtime(format!("the deploy lock on {}", host.name()), "no connection process id"));
        }
        host.run_root(&["mkdir", "-p", "--", super::layout::KIT])?;
        let out = host.run_root(&["sh", "-c", TAKE, "sh", DEPLOY_LOCK, who, &conn])?;
        match out.status {
            0 => Ok(DeployLock { watcher: out.stdout_str() }),
            HELD => Err(Error::usage(format!(
                "another deploy is running on {}: {}",
                host.name(),
                match out.stdout_str() {
                    s if s.is_empty() => "(holder unknown)".to_string(),
                    s => s,
                }
            ))
            .with_hint("wait for it to finish; a deploy whose connection was cut frees the lock by itself")),
            _ => Err(Error::runtime(format!("the deploy lock on {}", host.name()), out.tail(4))
                .with_hint("the Jetson needs util-linux's flock (Ubuntu has it)")),
        }
    }

    /// Gives the lock back.
    pub fn release(self, host: &mut Host) -> Result<()> {
        host.run_root(&["sh", "-c", GIVE, "sh", &self.watcher, DEPLOY_LOCK])?;
        Ok(())
    }
}

/// Runs `f` holding the deploy lock, and gives it back whatever `f` returns.
pub fn with_lock<T>(host: &mut Host, who: &str, f: impl FnOnce(&mut Host) -> Result<T>) -> Result<T> {
    let lock = DeployLock::take(host, who)?;
    let result = f(host);
    let released = lock.release(host);
    match (result, released) {
        (Ok(v), Ok(())) => Ok(v),
        (Ok(_), Err(e)) => Err(e),
        (Err(e), _) => Err(e),
    }
}

/// Who this deploy is, for the lock's owner file: the local user, machine and process, and the
/// device's time it started (set by the device, so clocks need not agree).
pub fn holder() -> String {
    let user = std::env::var("USER").unwrap_or_else(|_| "?".into());
    let machine = std::fs::read_to_string("/etc/hostname").map(|s| s.trim().to_string()).unwrap_or_else(|_| "?".into());
    format!("pepper-kit deploy by {user}@{machine}, pid {}", std::process::id())
}
