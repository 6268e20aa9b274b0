//! SSH targets (`ssh2`): key authentication (a key file, the agent, or the default keys in
//! `~/.ssh`), an optional password (from a prompt or `PEPPER_KIT_SSH_PASSWORD`, never a flag),
//! and host-key checking against a known_hosts file like OpenSSH's `StrictHostKeyChecking
//! accept-new`: a known key must match, an unknown host is refused unless `accept_new` (then
//! it is appended), and a changed key is always refused.

use std::io::{Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use ssh2::{CheckResult, HashType, HostKeyType, KnownHostFileKind, Session};

use super::secret::Secret;
use super::{CommandOutput, RunOptions, StreamKind, Target, quote_argv, timeout_error};
use crate::error::{Error, Result};

/// How to reach and trust a host.
#[derive(Clone, Debug)]
pub struct SshOptions {
    pub host: String,
    pub port: u16,
    pub user: String,
    /// A private key file; else the agent, else `~/.ssh/id_ed25519`, `id_ecdsa`, `id_rsa`.
    pub identity: Option<PathBuf>,
    /// The known_hosts file (default `~/.ssh/known_hosts`).
    pub known_hosts: PathBuf,
    /// Add an unknown host's key instead of refusing it.
    pub accept_new: bool,
    /// A password for password authentication or the key's passphrase. Never printed: its
    /// `Debug` is redacted.
    pub password: Option<Secret>,
    /// Connecting, handshake, authentication and each blocking SSH operation.
    pub io_timeout: Duration,
}

impl SshOptions {
    pub fn new(host: &str, port: u16, user: &str) -> Self {
        SshOptions {
            host: host.to_string(),
            port,
            user: user.to_string(),
            identity: None,
            known_hosts: default_known_hosts(),
            accept_new: false,
            password: None,
            io_timeout: Duration::from_secs(30),
        }
    }

    /// `user@host:port`.
    pub fn display(&self) -> String {
        format!("{}@{}:{}", self.user, self.host, self.port)
    }
}

/// `~/.ssh/known_hosts`.
pub fn default_known_hosts() -> PathBuf {
    home().join(".ssh/known_hosts")
}

fn home() -> PathBuf {
    std::env::var_os("HOME").map(PathBuf::from).unwrap_or_else(|| PathBuf::from("/root"))
}

/// A connected, authenticated host.
pub struct SshTarget {
    opts: SshOptions,
    session: Session,
}

impl std::fmt::Debug for SshTarget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SshTarget").field("target", &self.opts.display()).finish()
    }
}

/// The SHA-256 fingerprint of a host key as OpenSSH prints it (`SHA256:...`).
pub fn fingerprint(session: &Session) -> String {
    session.host_key_hash(HashType::Sha256).map(|h| format!("SHA256:{}", base64(h, false))).unwrap_or_default()
}

fn key_type_name(t: HostKeyType) -> &'static str {
    match t {
        HostKeyType::Rsa => "ssh-rsa",
        HostKeyType::Dss => "ssh-dss",
        HostKeyType::Ecdsa256 => "ecdsa-sha2-nistp256",
        HostKeyType::Ecdsa384 => "ecdsa-sha2-nistp384",
        HostKeyType::Ecdsa521 => "ecdsa-sha2-nistp521",
        HostKeyType::Ed25519 => "ssh-ed25519",
        _ => "unknown",
    }
}

/// Standard base64, with or without padding.
pub fn base64(data: &[u8], pad: bool) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in data.chunks(3) {
        let n = (c[0] as u32) << 16 | (*c.get(1).unwrap_or(&0) as u32) << 8 | *c.get(2).unwrap_or(&0) as u32;
        for i in 0..=c.len() {
            s.push(A[(n >> (18 - 6 * i) & 63) as usize] as char);
        }
        if pad {
            s.push_str(&"=".repeat(3 - c.len()));
        }
    }
    s
}

/// Decodes standard base64 (RFC 4648, `=` padding required on the last group); `None` on any
/// other character, a bad length or non-zero trailing bits.
pub fn base64_decode(text: &str) -> Option<Vec<u8>> {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let b = text.as_bytes();
    if !b.len().is_multiple_of(4) {
        return None;
    }
    let mut out = Vec::with_capacity(b.len() / 4 * 3);
    for (i, group) in b.chunks(4).enumerate() {
        let last = i == b.len() / 4 - 1;
        let pad = group.iter().rev().take_while(|&&c| c == b'=').count();
        if pad > 2 || (pad > 0 && !last) {
            return None;
        }
        let mut n = 0u32;
        for &c in &group[..4 - pad] {
            n = n << 6 | A.iter().position(|&a| a == c)? as u32;
        }
        n <<= 6 * pad as u32;
        let bytes = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
        let keep = 3 - pad;
        if bytes[keep..].iter().any(|&x| x != 0) {
            return None;
        }
        out.extend_from_slice(&bytes[..keep]);
    }
    Some(out)
}

/// The known_hosts name of a host: `host`, or `[host]:port` off port 22.
fn known_hosts_name(host: &str, port: u16) -> String {
    if port == 22 { host.to_string() } else { format!("[{host}]:{port}") }
}

impl SshTarget {
    /// Connects, checks the host key and authenticates.
    pub fn connect(opts: SshOptions) -> Result<SshTarget> {
        let who = opts.display();
        let addr = (opts.host.as_str(), opts.port)
            .to_socket_addrs()
            .map_err(|e| Error::runtime(&who, format!("cannot resolve {}: {e}", opts.host)))?
            .next()
            .ok_or_else(|| Error::runtime(&who, format!("{} has no address", opts.host)))?;
        let tcp = TcpStream::connect_timeout(&addr, opts.io_timeout).map_err(|e| {
            Error::runtime(&who, format!("cannot connect: {e}"))
                .with_hint("check the address, that the Jetson is on and its SSH server runs (port --port)")
        })?;
        let mut session = Session::new().map_err(|e| Error::runtime(&who, e.to_string()))?;
        session.set_tcp_stream(tcp);
        session.set_timeout(opts.io_timeout.as_millis() as u32);
        session.handshake().map_err(|e| Error::runtime(&who, format!("SSH handshake failed: {e}")))?;
        check_host_key(&session, &opts)?;
        authenticate(&session, &opts)?;
        // A keepalive every 5 s lets a silent command notice a dead connection.
        session.set_keepalive(true, 5);
        Ok(SshTarget { opts, session })
    }

    pub fn options(&self) -> &SshOptions {
        &self.opts
    }

    /// Opens a channel (or the SFTP subsystem). This is the one place where reconnecting is
    /// safe: nothing has run yet. When the connection was lost since the last command, connect
    /// again (same host-key checks) and retry once. A command that was running when the
    /// connection dropped is never retried: it is reported, and provision's rerun resumes.
    fn reconnecting<T>(&mut self, what: &str, open: impl Fn(&Session) -> Result<T, ssh2::Error>) -> Result<T> {
        match open(&self.session) {
            Ok(v) => Ok(v),
            Err(first) => {
                tracing::info!("{}: {first}; reconnecting", self.opts.display());
                let fresh = SshTarget::connect(self.opts.clone())
                    .map_err(|e| self.lost(what, format!("{first}; reconnecting failed: {e}")))?;
                self.session = fresh.session;
                eprintln!("warning: the connection to {} was lost; reconnected", self.opts.display());
                open(&self.session).map_err(|e| self.lost(what, e))
            }
        }
    }

    fn lost(&self, what: &str, e: impl std::fmt::Display) -> Error {
        Error::runtime(what, format!("connection to {} lost: {e}", self.opts.display()))
            .with_hint("check the network link and that the target is still up; rerun to resume (every step checks before it acts)")
    }
}

fn check_host_key(session: &Session, opts: &SshOptions) -> Result<()> {
    let who = opts.display();
    let (key, ktype) = session.host_key().ok_or_else(|| Error::runtime(&who, "the server sent no host key"))?;
    let fp = fingerprint(session);
    let mut kh = session.known_hosts().map_err(|e| Error::runtime(&who, e.to_string()))?;
    let file = &opts.known_hosts;
    if file.exists() {
        kh.read_file(file, KnownHostFileKind::OpenSSH)
            .map_err(|e| Error::input(file, format!("unreadable known_hosts: {e}")))?;
    }
    match kh.check_port(&opts.host, opts.port, key) {
        CheckResult::Match => Ok(()),
        CheckResult::Mismatch => Err(Error::runtime(
            &who,
            format!(
                "WARNING: the host key has CHANGED ({} {fp} is not the key recorded in {}). \
                 Someone may be intercepting the connection, or the Jetson was re-flashed. Refusing to connect",
                key_type_name(ktype),
                file.display()
            ),
        )
        .with_hint(format!(
            "if the Jetson was re-flashed, remove the old key with `ssh-keygen -f {} -R '{}'` and connect again with --accept-new",
            file.display(),
            known_hosts_name(&opts.host, opts.port)
        ))),
        CheckResult::NotFound if opts.accept_new => {
            append_known_host(file, &opts.host, opts.port, ktype, key)?;
            tracing::warn!("added {} key {fp} of {} to {}", key_type_name(ktype), who, file.display());
            eprintln!("warning: permanently added {} ({} {fp}) to {}", who, key_type_name(ktype), file.display());
            Ok(())
        }
        CheckResult::NotFound => Err(Error::runtime(
            &who,
            format!("unknown host: its {} key {fp} is not in {}", key_type_name(ktype), file.display()),
        )
        .with_hint("check the fingerprint on the Jetson (`ssh-keygen -lf /etc/ssh/ssh_host_ed25519_key.pub`), then rerun with --accept-new")),
        CheckResult::Failure => Err(Error::runtime(&who, format!("cannot check the host key against {}", file.display()))),
    }
}

fn append_known_host(file: &Path, host: &str, port: u16, ktype: HostKeyType, key: &[u8]) -> Result<()> {
    if let Some(dir) = file.parent().filter(|d| !d.as_os_str().is_empty() && !d.exists()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700));
    }
    let existing = std::fs::read(file).unwrap_or_default();
    let mut f = std::fs::OpenOptions::new().create(true).append(true).open(file).map_err(|e| Error::io(file, e))?;
    let sep = if existing.is_empty() || existing.ends_with(b"\n") { "" } else { "\n" };
    writeln!(f, "{sep}{} {} {}", known_hosts_name(host, port), key_type_name(ktype), base64(key, true))
        .map_err(|e| Error::io(file, e))
}

fn authenticate(session: &Session, opts: &SshOptions) -> Result<()> {
    let who = opts.display();
    let user = opts.user.as_str();
    let mut tried = Vec::new();
    if let Some(id) = &opts.identity {
        if !id.exists() {
            return Err(Error::input(id, "no such key file"));
        }
        match session.userauth_pubkey_file(user, None, id, opts.password.as_ref().map(Secret::expose)) {
            Ok(()) if session.authenticated() => return Ok(()),
            Ok(()) => {}
            Err(e) => tracing::debug!("key {} refused: {e}", id.display()),
        }
        tried.push(format!("key {}", id.display()));
    } else {
        if std::env::var_os("SSH_AUTH_SOCK").is_some() {
            if session.userauth_agent(user).is_ok() && session.authenticated() {
                return Ok(());
            }
            tried.push("the SSH agent".to_string());
        }
        for name in ["id_ed25519", "id_ecdsa", "id_rsa"] {
            let key = home().join(".ssh").join(name);
            if key.exists() {
                if session.userauth_pubkey_file(user, None, &key, opts.password.as_ref().map(Secret::expose)).is_ok()
                    && session.authenticated()
                {
                    return Ok(());
                }
                tried.push(format!("key {}", key.display()));
            }
        }
    }
    if let Some(pw) = &opts.password {
        if session.userauth_password(user, pw.expose()).is_ok() && session.authenticated() {
            return Ok(());
        }
        tried.push("a password".to_string());
    }
    let tried = if tried.is_empty() { "no key was found".to_string() } else { format!("tried {}", tried.join(", ")) };
    Err(Error::runtime(&who, format!("authentication failed ({tried})")).with_hint(
        "give a key with --identity, load it in ssh-agent, or set PEPPER_KIT_SSH_PASSWORD; \
         `pepper-kit provision --authorize-key` installs a technician's key",
    ))
}

impl Target for SshTarget {
    fn name(&self) -> String {
        self.opts.display()
    }

    fn exec(&mut self, argv: &[String], mut opts: RunOptions<'_>) -> Result<CommandOutput> {
        if argv.is_empty() {
            return Err(Error::usage("empty command"));
        }
        let cmdline = quote_argv(argv);
        let what = format!("`{cmdline}` on {}", self.opts.display());
        let mut ch = self.reconnecting(&what, |s| s.channel_session())?;
        ch.exec(&cmdline).map_err(|e| self.lost(&what, e))?;
        if let Some(data) = opts.stdin {
            ch.write_all(data).map_err(|e| self.lost(&what, e))?;
        }
        ch.send_eof().map_err(|e| self.lost(&what, e))?;
        let deadline = opts.timeout.map(|t| Instant::now() + t);
        let mut out = CommandOutput::default();
        let mut buf = [0u8; 16384];
        // Non-blocking reads of both streams, so a chatty stderr never stalls stdout.
        self.session.set_blocking(false);
        let result = (|| -> Result<()> {
            loop {
                let mut progressed = false;
                for kind in [StreamKind::Stdout, StreamKind::Stderr] {
                    let mut stream = ch.stream(if kind == StreamKind::Stdout { 0 } else { 1 });
                    match stream.read(&mut buf) {
                        Ok(0) => {}
                        Ok(n) => {
                            progressed = true;
                            if let Some(cb) = opts.on_output.as_mut() {
                                cb(kind, &buf[..n]);
                            }
                            match kind {
                                StreamKind::Stdout => out.stdout.extend_from_slice(&buf[..n]),
                                StreamKind::Stderr => out.stderr.extend_from_slice(&buf[..n]),
                            }
                        }
                        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                        Err(e) => return Err(self.lost(&what, e)),
                    }
                }
                if ch.eof() && !progressed {
                    return Ok(());
                }
                if deadline.is_some_and(|d| Instant::now() > d) {
                    return Err(timeout_error(&what, opts.timeout.unwrap_or_default()));
                }
                if !progressed {
                    // Detect a dead connection even when the command is silent.
                    std::thread::sleep(Duration::from_millis(10));
                    // (-37 is LIBSSH2_ERROR_EAGAIN: nothing sent yet, not an error)
                    if let Err(e) = self.session.keepalive_send()
                        && e.code() != ssh2::ErrorCode::Session(-37)
                    {
                        return Err(self.lost(&what, e));
                    }
                }
            }
        })();
        if let Err(e) = result {
            // Still non-blocking: do not wait for the remote command to end (sshd only
            // answers the close once it has), just give the channel up.
            let _ = ch.close();
            drop(ch);
            self.session.set_blocking(true);
            return Err(e);
        }
        self.session.set_blocking(true);
        ch.wait_close().map_err(|e| self.lost(&what, e))?;
        let signal = ch.exit_signal().ok().and_then(|s| s.exit_signal);
        out.status = match signal {
            Some(sig) => 128 + signal_number(&sig),
            None => ch.exit_status().map_err(|e| self.lost(&what, e))?,
        };
        Ok(out)
    }

    fn upload(&mut self, data: &[u8], path: &str, mode: u32) -> Result<()> {
        self.upload_progress(data, path, mode, &mut |_| true)
    }

    fn upload_progress(
        &mut self,
        data: &[u8],
        path: &str,
        mode: u32,
        progress: &mut dyn FnMut(u64) -> bool,
    ) -> Result<()> {
        let what = format!("upload of {path} to {}", self.opts.display());
        let sftp = self.reconnecting(&what, |s| s.sftp())?;
        let p = Path::new(path);
        let flags = ssh2::OpenFlags::WRITE | ssh2::OpenFlags::CREATE | ssh2::OpenFlags::TRUNCATE;
        let mut f = sftp
            .open_mode(p, flags, mode as i32, ssh2::OpenType::File)
            .map_err(|e| Error::runtime(&what, format!("cannot create the file: {e}")))?;
        let mut written = 0u64;
        for chunk in data.chunks(1 << 20) {
            f.write_all(chunk).map_err(|e| self.lost(&what, e))?;
            written += chunk.len() as u64;
            if !progress(written) {
                return Err(Error::runtime(&what, "interrupted"));
            }
        }
        f.fsync().ok();
        drop(f);
        // The mode given at creation is masked by the server's umask; set it exactly.
        let stat = ssh2::FileStat { size: None, uid: None, gid: None, perm: Some(mode), atime: None, mtime: None };
        sftp.setstat(p, stat).map_err(|e| Error::runtime(&what, format!("cannot set the mode: {e}")))
    }

    fn download(&mut self, path: &str) -> Result<Option<Vec<u8>>> {
        let what = format!("download of {path} from {}", self.opts.display());
        let sftp = self.reconnecting(&what, |s| s.sftp())?;
        let mut f = match sftp.open(Path::new(path)) {
            Ok(f) => f,
            // SSH_FX_NO_SUCH_FILE
            Err(e) if e.code() == ssh2::ErrorCode::SFTP(2) => return Ok(None),
            Err(e) => return Err(Error::runtime(&what, e.to_string())),
        };
        let mut data = Vec::new();
        f.read_to_end(&mut data).map_err(|e| self.lost(&what, e))?;
        Ok(Some(data))
    }
}

fn signal_number(name: &str) -> i32 {
    match name {
        "HUP" => 1,
        "INT" => 2,
        "QUIT" => 3,
        "ABRT" => 6,
        "KILL" => 9,
        "SEGV" => 11,
        "PIPE" => 13,
        "ALRM" => 14,
        "TERM" => 15,
        _ => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_the_rfc_vectors() {
        for (raw, enc) in [("", ""), ("f", "Zg=="), ("fo", "Zm8="), ("foo", "Zm9v"), ("foobar", "Zm9vYmFy")] {
            assert_eq!(base64(raw.as_bytes(), true), enc);
        }
        assert_eq!(base64(b"fo", false), "Zm8");
        for (raw, enc) in [("", ""), ("f", "Zg=="), ("fo", "Zm8="), ("foo", "Zm9v"), ("foobar", "Zm9vYmFy")] {
            assert_eq!(base64_decode(enc).as_deref(), Some(raw.as_bytes()), "{enc}");
        }
        for bad in ["Zg", "Zg=a", "Z===", "Zh==", "Zm9v!A==", "Zg==Zg=="] {
            assert_eq!(base64_decode(bad), None, "{bad}");
        }
    }

    #[test]
    fn the_options_show_no_password() {
        let mut o = SshOptions::new("jetson", 22, "tech");
        o.password = Some("tech-pa55 word".into());
        let shown = format!("{o:?} {o:#?}");
        assert!(!shown.contains("pa55") && shown.contains("password: Some(********)"), "{shown}");
    }

    #[test]
    fn known_hosts_names_follow_openssh() {
        assert_eq!(known_hosts_name("jetson", 22), "jetson");
        assert_eq!(known_hosts_name("127.0.0.1", 2222), "[127.0.0.1]:2222");
    }
}
