//! `pepper-kit flash list-devices | sd | l4t`: the command line over [`crate::flash`].

use std::io::{BufRead, IsTerminal, Write};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use zeroize::Zeroize;

use super::Output;
use super::connect::SshFlags;
use crate::config::Settings;
use crate::error::{Error, Result};
use crate::flash::l4t::{self, DefaultUser, L4tRequest, Storage};
use crate::flash::safety::{self, ImageFacts, human_size};
use crate::flash::sd::{self, SdRequest};
use crate::flash::sysfs::{HostRoots, Snapshot};
use crate::flash::write::{Stage, Stats};
use crate::flash::{firstboot, qspi};
use crate::remote::facts::{Facts, QspiSupport};
use crate::remote::secret::Secret;

#[derive(Debug, Subcommand)]
pub enum FlashCommand {
    /// Drives that could take an SD image, each with the reasons it is excluded.
    ListDevices(ListArgs),
    /// Write a JetPack SD-card image (.img, .xz, .zip) to a drive, then verify it.
    Sd(SdArgs),
    /// Flash a Jetson in force-recovery mode from the Linux_for_Tegra BSP.
    L4t(L4tArgs),
}

#[derive(Debug, Args, Clone)]
pub struct SysArgs {
    /// Where sysfs is mounted: for running inside a chroot or a container that mounts the
    /// host's sysfs elsewhere.
    #[arg(long, value_name = "DIR", default_value = "/sys")]
    pub sysfs_root: PathBuf,
}

#[derive(Debug, Args)]
pub struct ListArgs {
    #[command(flatten)]
    pub sys: SysArgs,
    /// Also judge the drives against this image (its size, the drive holding it).
    #[arg(long, value_name = "FILE")]
    pub image: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct SdArgs {
    /// The image: raw .img, .img.xz or .zip (told by content).
    #[arg(long, value_name = "FILE")]
    pub image: PathBuf,
    /// The whole drive to write (e.g. /dev/sdb); never chosen automatically.
    #[arg(long, value_name = "DEV")]
    pub device: PathBuf,
    /// The published SHA-256, of the download or of the decompressed image.
    #[arg(long, value_name = "HEX")]
    pub sha256: Option<String>,
    /// Do not ask: the drive's model and size are still printed.
    #[arg(long)]
    pub yes: bool,
    /// Accept a regular file as --device (writes the image into the file, in place).
    #[arg(long)]
    pub allow_file_target: bool,
    /// The image's JetPack major release [default: from the file name, e.g. jp62-...].
    #[arg(long, value_name = "5|6", value_parser = clap::value_parser!(u32).range(5..=6))]
    pub jetpack: Option<u32>,
    /// Before writing, read the QSPI firmware of the running Jetson `[USER@]HOST[:PORT]` over SSH
    /// and refuse an image it cannot boot (a JetPack 6 image on factory firmware).
    #[arg(long, value_name = "HOST")]
    pub check_qspi_host: Option<String>,
    /// First boot: the Jetson's hostname, written into the card's root filesystem (needs root).
    #[arg(long, value_name = "NAME")]
    pub hostname: Option<String>,
    /// First boot: create this user (key login, passwordless sudo) and skip the oem-config wizard.
    #[arg(long, value_name = "USER")]
    pub user: Option<String>,
    /// First boot: authorize this OpenSSH public key (.pub) for --user.
    #[arg(long, value_name = "PUBFILE", requires = "user")]
    pub ssh_key: Option<PathBuf>,
    #[command(flatten)]
    pub ssh: SshFlags,
    #[command(flatten)]
    pub sys: SysArgs,
}

/// Connects to a running Jetson (`[USER@]HOST[:PORT]` or a `[targets]` name) for the QSPI
/// checks and gathers its facts.
fn jetson_facts(ssh: &SshFlags, host: &str, settings: &Settings) -> Result<(String, Facts)> {
    let (name, connect) = ssh.for_host(host).targets(settings)?.pop().expect("one host");
    let mut t = connect()?;
    Ok((name, Facts::gather(t.as_mut())?))
}

#[derive(Debug, Args)]
pub struct L4tArgs {
    /// The Linux_for_Tegra folder (after apply_binaries.sh).
    #[arg(long, value_name = "DIR")]
    pub bsp: PathBuf,
    /// jetson-orin-nano-devkit or jetson-orin-nano-devkit-super.
    #[arg(long, default_value = "jetson-orin-nano-devkit")]
    pub board: String,
    /// Where the system goes.
    #[arg(long, value_enum)]
    pub storage: Storage,
    /// Print the exact commands and the preflight; run nothing (exit 1 when a check fails).
    #[arg(long)]
    pub check: bool,
    /// Only update the QSPI boot firmware (needed before a JetPack 6 SD image boots on factory firmware).
    #[arg(long)]
    pub qspi_only: bool,
    /// The partition name the storage is flashed through [default: nvme0n1p1, mmcblk0p1, sda1].
    #[arg(long, value_name = "PART")]
    pub external_device: Option<String>,
    /// The first user, created for a headless first boot (password: $PEPPER_KIT_JETSON_PASSWORD or a prompt).
    #[arg(long, default_value = "pepper")]
    pub user: String,
    /// The Jetson's hostname.
    #[arg(long, default_value = "pepper-jetson")]
    pub hostname: String,
    /// Skip l4t_create_default_user.sh (oem-config then runs on first boot).
    #[arg(long)]
    pub no_default_user: bool,
    /// Flash even when the host preflight fails (an unsupported host you know works).
    #[arg(long)]
    pub skip_preflight: bool,
    /// Do not ask for confirmation.
    #[arg(long)]
    pub yes: bool,
    /// The log file [default: ./pepper-kit-flash-l4t.log].
    #[arg(long, value_name = "FILE", default_value = "pepper-kit-flash-l4t.log")]
    pub log: PathBuf,
    /// After flashing, wait for the Jetson `[USER@]HOST[:PORT]` to come up on SSH, read its QSPI
    /// firmware back and check it is the BSP's release.
    #[arg(long, value_name = "HOST")]
    pub verify_host: Option<String>,
    /// How long --verify-host waits for the Jetson to boot and answer on SSH.
    #[arg(long, default_value_t = 600, value_name = "SECONDS")]
    pub verify_timeout: u64,
    #[command(flatten)]
    pub ssh: SshFlags,
    #[command(flatten)]
    pub sys: SysArgs,
}

pub fn run(cmd: FlashCommand, settings: &Settings, out: &Output) -> Result<()> {
    match cmd {
        FlashCommand::ListDevices(a) => list(a, out),
        FlashCommand::Sd(a) => flash_sd(a, settings, out),
        FlashCommand::L4t(a) => flash_l4t(a, settings, out),
    }
}

/// `--check-qspi-host`: refuses (before anything is written) an image the Jetson cannot boot.
fn check_qspi_for_image(a: &SdArgs, settings: &Settings, out: &Output) -> Result<Option<qspi::QspiCheck>> {
    let Some(host) = &a.check_qspi_host else { return Ok(None) };
    let check = qspi::check_image_for_jetson(&a.image, a.jetpack, || jetson_facts(&a.ssh, host, settings))?;
    out.record(&serde_json::json!({"event": "qspi", "check": check}));
    let (who, jp) = (&check.host, check.image_jetpack);
    let have = check.firmware.as_ref().map(|f| format!("{} ({})", f.raw, f.version())).unwrap_or("?".into());
    match &check.support {
        QspiSupport::Newer { .. } => eprintln!(
            "warning: {who} has QSPI firmware {have}, newer than this JetPack {jp} image's; NVIDIA matches the \
             firmware to its release, so it may not boot: reflash the QSPI from a JetPack {jp} BSP \
             (`pepper-kit flash l4t --qspi-only`) if it does not"
        ),
        _ => {
            if !out.json {
                eprintln!("QSPI firmware of {who}: {have}, boots JetPack {jp} images");
            }
        }
    }
    Ok(Some(check))
}

/// `--verify-host`: waits for the flashed Jetson on SSH and reads its QSPI firmware back.
fn verify_qspi(host: &str, a: &L4tArgs, bsp: &l4t::Bsp, settings: &Settings, out: &Output) -> Result<()> {
    let r = qspi::verify_after_flash(
        host,
        &bsp.release,
        Duration::from_secs(a.verify_timeout),
        Duration::from_secs(5),
        &mut || jetson_facts(&a.ssh, host, settings),
    );
    let v = r?;
    out.record(
        &serde_json::json!({"event": "qspi_verify", "host": v.host, "firmware": v.firmware, "bsp": bsp.release}),
    );
    out.text(format!("QSPI firmware of {}: {} matches the BSP's {}", v.host, v.firmware.raw, bsp.release));
    Ok(())
}

fn list(a: ListArgs, out: &Output) -> Result<()> {
    let snap = Snapshot::read_host(&HostRoots::with_sysfs(&a.sys.sysfs_root));
    let mut facts = ImageFacts::default();
    if let Some(img) = &a.image {
        use std::os::unix::fs::MetadataExt;
        let m = std::fs::metadata(img).map_err(|e| Error::io(img, e))?;
        let canon = std::fs::canonicalize(img).map_err(|e| Error::io(img, e))?;
        facts.stored_on =
            safety::stored_on(&snap, Some((libc::major(m.dev()), libc::minor(m.dev()))), &canon.to_string_lossy());
        // The raw size is exact for .img; compressed images are judged by size in `flash sd`.
        if crate::flash::image::detect_format(img)? == crate::flash::image::Format::Raw {
            facts.size_bytes = Some(m.len());
        }
    }
    let mut text = format!("{:<10} {:>9} {:<6} {:<3} {:<32} {}\n", "DEVICE", "SIZE", "TRAN", "RM", "MODEL", "STATUS");
    for d in &snap.drives {
        let why = safety::exclusions(&snap, d, &facts);
        let mounted: Vec<String> = snap
            .mounts
            .iter()
            .filter(|m| {
                snap.block_name_of_source(&m.source).is_some_and(|b| snap.underlying_drives(&b).contains(&d.name))
            })
            .map(|m| format!("{} on {}", m.source, m.target))
            .collect();
        out.record(&serde_json::json!({
            "device": d.dev_path(), "size_bytes": d.size_bytes, "vendor": d.vendor, "model": d.model,
            "removable": d.removable, "read_only": d.read_only, "transport": d.transport, "mounted": mounted,
            "candidate": why.is_empty(), "excluded": why.iter().map(|w| w.to_string()).collect::<Vec<_>>(),
        }));
        let status = if why.is_empty() {
            "candidate".to_string()
        } else {
            format!("excluded: {}", why.iter().map(|w| w.to_string()).collect::<Vec<_>>().join("; "))
        };
        text.push_str(&format!(
            "{:<10} {:>9} {:<6} {:<3} {:<32} {}\n",
            d.dev_path(),
            human_size(d.size_bytes),
            d.transport,
            if d.removable { "yes" } else { "no" },
            d.label(),
            status
        ));
    }
    text.push_str("\nNothing is selected automatically: pass the drive with --device.");
    out.text(text);
    Ok(())
}

/// Sets a flag on SIGINT/SIGTERM; a second signal exits at once.
pub(super) fn cancel_flag() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        let _ = signal_hook::flag::register_conditional_shutdown(sig, 130, flag.clone());
        let _ = signal_hook::flag::register(sig, flag.clone());
    }
    flag
}

pub(super) fn bar(out: &Output) -> ProgressBar {
    if out.json || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(0);
    pb.set_style(
        ProgressStyle::with_template(
            "{prefix:>7} [{bar:30}] {bytes}/{total_bytes} {binary_bytes_per_sec} eta {eta} {msg}",
        )
        .expect("template")
        .progress_chars("=> "),
    );
    pb
}

pub(super) fn confirm_terminal(prompt: &str, expect: &str) -> Result<bool> {
    if !std::io::stdin().is_terminal() {
        return Err(Error::usage("refusing without --yes: standard input is not a terminal, so nobody can confirm")
            .with_hint("check the device with `pepper-kit flash list-devices`, then add --yes"));
    }
    eprint!("{prompt}");
    let _ = std::io::stderr().flush();
    let mut line = String::new();
    std::io::stdin().lock().read_line(&mut line).map_err(|e| Error::runtime("confirmation", e.to_string()))?;
    Ok(line.trim() == expect)
}

fn flash_sd(a: SdArgs, settings: &Settings, out: &Output) -> Result<()> {
    // Refused before anything is read or written: customising needs root (it mounts).
    if a.hostname.is_some() || a.user.is_some() || a.ssh_key.is_some() {
        firstboot::require_root()?;
    }
    let custom = firstboot::Customisation {
        hostname: a.hostname.clone(),
        user: a.user.clone(),
        ssh_key: a.ssh_key.as_deref().map(firstboot::read_public_key).transpose()?,
    };
    custom.validate()?;
    let qspi_check = check_qspi_for_image(&a, settings, out)?;
    let req = SdRequest {
        image: a.image.clone(),
        device: a.device.clone(),
        sha256: a.sha256.clone(),
        allow_file_target: a.allow_file_target,
        roots: HostRoots::with_sysfs(&a.sys.sysfs_root),
    };
    let cancel = cancel_flag();
    let pb = bar(out);
    let mut last_stage = None;
    let mut last_event = std::time::Instant::now();
    let yes = a.yes;
    let mut confirm = |t: &sd::TargetDesc, info: &crate::flash::image::ImageInfo| -> Result<bool> {
        pb.suspend(|| {
            let head = format!(
                "image {} ({:?}, {} to write, sha256 {})\nERASE and write {t}",
                info.path.display(),
                info.format,
                human_size(info.image_bytes),
                info.image_sha256
            );
            let head = t.warnings.iter().fold(head, |h, w| format!("{h}\nwarning: {w}"));
            out.record(&serde_json::json!({"event": "target", "target": t, "image": info}));
            if yes {
                if !out.json {
                    eprintln!("{head}");
                }
                Ok(true)
            } else {
                confirm_terminal(&format!("{head}\nEverything on it is lost. Type yes to continue: "), "yes")
            }
        })
    };
    let mut progress = |s: &Stats| {
        if last_stage != Some(s.stage) {
            last_stage = Some(s.stage);
            pb.reset();
            pb.set_length(s.total);
            pb.set_prefix(match s.stage {
                Stage::Check => "check",
                Stage::Write => "write",
                Stage::Verify => "verify",
            });
            out.record(&serde_json::json!({"event": "stage", "stage": s.stage}));
        }
        pb.set_length(s.total.max(s.done));
        pb.set_position(s.done);
        if s.stage == Stage::Write {
            pb.set_message(format!("bottleneck: {}", s.bottleneck()));
        } else {
            pb.set_message("");
        }
        if out.json && last_event.elapsed() > Duration::from_secs(2) {
            last_event = std::time::Instant::now();
            out.record(&serde_json::json!({"event": "progress", "stage": s.stage, "done": s.done, "total": s.total}));
        }
    };
    let r = sd::flash(&req, &cancel, &mut confirm, &mut progress);
    pb.finish_and_clear();
    let r = r?;
    out.record(&serde_json::json!({"event": "done", "report": r}));
    out.text(format!(
        "wrote {} to {} in {:.1} s ({:.1} MB/s, bottleneck: {}); verified by reading back at {:.1} MB/s, sha256 {}",
        human_size(r.write.bytes),
        r.target,
        r.write.seconds,
        r.write.mb_per_s,
        r.write.bottleneck,
        r.verify.mb_per_s,
        r.verify.sha256
    ));
    match &qspi_check {
        Some(c) => out.text(format!(
            "QSPI firmware checked: {} has {}, which boots JetPack {} images",
            c.host,
            c.firmware.as_ref().map(|f| f.raw.as_str()).unwrap_or("?"),
            c.image_jetpack
        )),
        None => out.text(
            "note: a JetPack 6 SD image needs 36.x QSPI firmware; a devkit on JetPack 5 firmware (35.x, \
             bios_version 5.0-35550185) needs `pepper-kit flash l4t --qspi-only` or NVIDIA's updater first \
             (check a running Jetson with --check-qspi-host)",
        ),
    }
    if custom.is_empty() {
        return Ok(());
    }
    let rep = firstboot::customise_written(&a.device, &HostRoots::with_sysfs(&a.sys.sysfs_root), &custom)?;
    out.record(&serde_json::json!({"event": "firstboot", "report": rep}));
    let mut text = format!(
        "first boot, in partition {} ({:?}, ext4 {}) at offset {}:\n",
        rep.partition.index,
        rep.partition.name,
        rep.partition.label.as_deref().unwrap_or("?"),
        rep.partition.offset
    );
    for c in &rep.changed {
        text += &format!("  - {c}\n");
    }
    for l in &rep.landed {
        text += &format!("  [{}] {}: {}\n", if l.ok { "ok" } else { "FAIL" }, l.what, l.detail);
    }
    out.text(text.trim_end());
    Ok(())
}

fn password() -> Result<Option<Secret>> {
    if let Ok(p) = std::env::var("PEPPER_KIT_JETSON_PASSWORD") {
        return Ok(Some(p.into()));
    }
    if !std::io::stdin().is_terminal() {
        return Ok(None);
    }
    eprint!("password for the Jetson's first user: ");
    let _ = std::io::stderr().flush();
    // Turn the terminal's echo off while the password is typed.
    // SAFETY: termios calls on stdin, which is a terminal; the old state is restored.
    let mut old: libc::termios = unsafe { std::mem::zeroed() };
    let have = unsafe { libc::tcgetattr(0, &mut old) } == 0;
    if have {
        let mut quiet = old;
        quiet.c_lflag &= !libc::ECHO;
        unsafe { libc::tcsetattr(0, libc::TCSANOW, &quiet) };
    }
    let mut line = String::new();
    let r = std::io::stdin().lock().read_line(&mut line);
    if have {
        unsafe { libc::tcsetattr(0, libc::TCSANOW, &old) };
    }
    eprintln!();
    r.map_err(|e| Error::runtime("password", e.to_string()))?;
    let pw = Secret::new(line.trim_end_matches(['\n', '\r']));
    line.zeroize();
    Ok(Some(pw))
}

fn flash_l4t(a: L4tArgs, settings: &Settings, out: &Output) -> Result<()> {
    let bsp = l4t::Bsp::open(&a.bsp, &a.board)?;
    let pw = if a.no_default_user || a.check || a.qspi_only { None } else { password()? };
    if !a.no_default_user && !a.check && !a.qspi_only && pw.is_none() {
        return Err(Error::usage("no password for the Jetson's first user")
            .with_hint("set PEPPER_KIT_JETSON_PASSWORD, run in a terminal, or add --no-default-user"));
    }
    let req = L4tRequest {
        board: a.board.clone(),
        storage: a.storage,
        default_user: (!a.no_default_user).then(|| DefaultUser {
            user: a.user.clone(),
            password: pw,
            hostname: a.hostname.clone(),
        }),
        external_device: a.external_device.clone(),
        qspi_only: a.qspi_only,
    };
    let prep = l4t::prepare(&bsp, &req, &a.sys.sysfs_root)?;
    let (steps, findings, devices) = (&prep.steps, &prep.findings, &prep.devices);
    out.record(&serde_json::json!({"event": "plan", "bsp": bsp, "configs": bsp.flash_configs(), "commands": steps.iter().map(|s| serde_json::json!({"stage": s.stage, "argv_shown": s.display(), "argv": s.argv})).collect::<Vec<_>>()}));
    for f in findings {
        out.record(&serde_json::json!({"event": "preflight", "finding": f}));
    }
    let mut text = format!(
        "BSP {} ({}, JetPack {})\nflash configs from {}\ncommands (run as root in the BSP folder):\n",
        bsp.dir.display(),
        bsp.release,
        bsp.jetpack,
        bsp.flash_configs().source
    );
    for s in steps {
        text.push_str(&format!("  {}\n", s.display()));
    }
    text.push_str("preflight:\n");
    for f in findings {
        text.push_str(&format!("  [{}] {}: {}\n", if f.ok { "ok" } else { "FAIL" }, f.check, f.detail));
        if let Some(h) = &f.hint {
            text.push_str(&format!("         {h}\n"));
        }
    }
    out.text(text.trim_end());
    if a.check {
        return prep.check_result();
    }
    prep.blocking(a.skip_preflight)?;
    if !a.yes
        && !confirm_terminal(
            &format!(
                "flash {} ({}) with {} onto {:?}? Type yes: ",
                devices[0].module, devices[0].port, bsp.release, a.storage
            ),
            "yes",
        )?
    {
        return Err(Error::usage("not confirmed; nothing was run"));
    }
    let names = l4t::stage_names(steps);
    let pb = if out.json || !std::io::stderr().is_terminal() {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(names.len() as u64)
    };
    pb.set_style(ProgressStyle::with_template("[{bar:20}] {pos}/{len} {prefix}: {wide_msg}").expect("template"));
    let cancel = cancel_flag();
    let r = l4t::run(&bsp, &req, steps, &a.log, &cancel, &mut |e| match e {
        l4t::Event::Stage { index, name, .. } => {
            pb.set_position(*index as u64);
            pb.set_prefix(name.clone());
            out.record(e);
        }
        l4t::Event::Line { line } => {
            pb.set_message(line.clone());
            if out.json {
                out.record(e);
            }
        }
    });
    pb.finish_and_clear();
    let r = r?;
    out.record(&serde_json::json!({"event": "done", "report": r}));
    out.text(format!("flash successful ({} stages); log: {}", r.stages_done.len(), r.log.display()));
    if !r.rootfs_restored.is_empty() {
        out.text(format!(
            "the BSP's rootfs/ is as it was: restored {} paths the default-user script had changed",
            r.rootfs_restored.len()
        ));
    }
    match &a.verify_host {
        Some(h) => verify_qspi(h, &a, &bsp, settings, out),
        None => Ok(()),
    }
}
