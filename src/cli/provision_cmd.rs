//! `pepper-kit provision`: plan and apply the provisioning steps on one or more Jetsons
//! (in parallel), with a progress bar per host and step on stderr, or JSON event lines.

use std::path::PathBuf;
use std::sync::Mutex;

use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::Output;
use super::connect::{ConnectArgs, host};
use crate::error::{Error, Result};
use crate::provision::{self, Mode, Status, Wanted, defaults, steps};
use crate::remote::facts::Facts;

#[derive(Debug, Args)]
pub struct ProvisionArgs {
    #[command(flatten)]
    pub connect: ConnectArgs,
    /// Print the plan (exact commands) and change nothing.
    #[arg(long)]
    pub check: bool,
    /// Show the before/after of every file a step changes.
    #[arg(long)]
    pub diff: bool,
    /// The Jetson's hostname [default: leave it].
    #[arg(long)]
    pub hostname: Option<String>,
    /// A public key file (one or more keys, `#` comments) to add to the login user's authorized_keys.
    #[arg(long, value_name = "FILE")]
    pub authorize_key: Option<PathBuf>,
    /// nvpmodel power mode by name [default: jetson.configured_mode of the kit, 7W].
    #[arg(long)]
    pub power_mode: Option<String>,
    /// Kit description file [default: ./kit.toml, else the built-in kit].
    #[arg(long, value_name = "FILE")]
    pub kit: Option<PathBuf>,
    /// Wanted swap on disk in MiB (/swapfile; JetPack's zram is RAM and does not count).
    #[arg(long, default_value_t = defaults::SWAP_MIB)]
    pub swap_mib: u64,
    /// The Jetson's Ethernet port that goes to Pepper.
    #[arg(long, default_value = defaults::LINK_INTERFACE)]
    pub link_interface: String,
    /// The Jetson's static address on the Pepper link.
    #[arg(long, default_value = defaults::LINK_ADDRESS)]
    pub link_address: String,
    /// Pepper's address on the link.
    #[arg(long, default_value = defaults::PEPPER_IP)]
    pub pepper_ip: String,
    /// The robot's NAOqi version (2.9: port 9503 with credentials; older: 9559).
    #[arg(long, default_value = defaults::NAOQI_VERSION)]
    pub naoqi_version: String,
    /// The NAOqi user; the password comes from PEPPER_KIT_NAOQI_PASSWORD, never a flag.
    #[arg(long, default_value = defaults::NAOQI_USER)]
    pub naoqi_user: String,
}

pub fn run(args: ProvisionArgs, settings: &crate::config::Settings, out: &Output) -> Result<()> {
    let power_mode = crate::kit::Kit::power_mode(args.power_mode.as_deref(), args.kit.as_deref())?;
    let authorize_keys = match &args.authorize_key {
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| Error::io(p, e))?;
            provision::input::parse_public_keys(&p.display().to_string(), &text)?
        }
        None => vec![],
    };
    let wanted = Wanted {
        hostname: args.hostname.clone(),
        authorize_keys,
        power_mode,
        swap_mib: args.swap_mib,
        link_interface: args.link_interface.clone(),
        link_address: args.link_address.clone(),
        pepper_ip: args.pepper_ip.clone(),
        naoqi_version: args.naoqi_version.clone(),
        naoqi_user: args.naoqi_user.clone(),
        naoqi_password: std::env::var("PEPPER_KIT_NAOQI_PASSWORD").ok().map(Into::into),
        provision: settings.provision.clone(),
    };
    // Every string is checked before any host is contacted.
    wanted.validate()?;
    let mode = Mode { check: args.check };
    let targets = args.connect.targets(settings)?;
    let mp = MultiProgress::with_draw_target(if out.json {
        ProgressDrawTarget::hidden()
    } else {
        ProgressDrawTarget::stderr()
    });
    let nsteps = steps::all().len() as u64;
    let style = ProgressStyle::with_template("{spinner} {prefix:.bold} [{bar:20}] {pos}/{len} {msg}")
        .expect("valid template")
        .progress_chars("=> ");
    let results: Mutex<Vec<(String, Result<Vec<provision::StepReport>>)>> = Mutex::new(Vec::new());
    let print = Mutex::new(());
    std::thread::scope(|s| {
        for (name, connect) in targets {
            let (mp, style, wanted, results, print) = (&mp, style.clone(), &wanted, &results, &print);
            s.spawn(move || {
                let bar = mp.add(ProgressBar::new(nsteps).with_style(style).with_prefix(name.clone()));
                bar.enable_steady_tick(std::time::Duration::from_millis(200));
                bar.set_message("connecting");
                let res = (|| {
                    let mut h = host(connect)?;
                    bar.set_message("gathering facts");
                    let facts = Facts::gather(h.target.as_mut())?;
                    out.record(&serde_json::json!({"event": "facts", "host": name, "facts": facts}));
                    let mut progress = |step: &provision::Step, what: &str| {
                        bar.set_message(format!("{}: {}", step.id, what));
                    };
                    let mut report = |r: &provision::StepReport| {
                        bar.inc(1);
                        let _g = print.lock();
                        out.record(r);
                        if !out.json {
                            mp.suspend(|| out.text(provision::report_text(r, args.diff)));
                        }
                    };
                    provision::provision_host(&mut h, &facts, wanted, mode, &mut progress, &mut report)
                })();
                bar.finish_and_clear();
                results.lock().expect("not poisoned").push((name, res));
            });
        }
    });
    let results = results.into_inner().expect("not poisoned");
    let mut failed = Vec::new();
    let mut first_err: Option<Error> = None;
    for (name, res) in results {
        match res {
            Ok(reports) => {
                let count = |st: Status| reports.iter().filter(|r| r.status == st).count();
                let summary = serde_json::json!({
                    "event": "host_done", "host": name, "check": args.check,
                    "unchanged": count(Status::Unchanged), "changed": count(Status::Changed),
                    "would_change": count(Status::WouldChange),
                    "skipped": count(Status::Skipped), "failed": count(Status::Failed),
                    "expected_minutes": reports.iter().filter(|r| r.status == Status::WouldChange).filter_map(|r| r.expected_minutes).sum::<u32>(),
                });
                out.record(&summary);
                out.text(format!(
                    "{name}: {} unchanged, {} changed, {} would change, {} skipped, {} failed",
                    summary["unchanged"],
                    summary["changed"],
                    summary["would_change"],
                    summary["skipped"],
                    summary["failed"]
                ));
                if args.check && summary["expected_minutes"].as_u64().unwrap_or(0) > 0 {
                    out.text(format!("{name}: the changes would take about {} min", summary["expected_minutes"]));
                }
                if count(Status::Failed) > 0 {
                    failed.push(name);
                }
            }
            Err(e) => {
                out.record(&serde_json::json!({"event": "host_failed", "host": name, "error": e.to_string(), "hint": e.hint()}));
                failed.push(name.clone());
                if first_err.is_none() {
                    first_err = Some(e);
                }
            }
        }
    }
    if let Some(e) = first_err {
        return Err(e);
    }
    if !failed.is_empty() {
        return Err(Error::runtime("provision", format!("a step failed on {}", failed.join(", ")))
            .with_hint("fix the cause shown above and rerun: finished steps are checked and left unchanged"));
    }
    Ok(())
}
