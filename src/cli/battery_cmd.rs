//! `pepper-kit battery budget`: runtime per Jetson power mode against the required minutes;
//! `pepper-kit battery measure`: the Jetson's measured input power (its INA3221 over SSH, or a
//! tegrastats log) turned into the runtime on the kit's pack.

use std::path::PathBuf;
use std::time::Duration;

use clap::{Args, Subcommand};

use super::Output;
use super::connect::ConnectArgs;
use super::kit_cmd::KitArgs;
use crate::battery::load;
use crate::battery::measure::{self, Prediction, Stats};
use crate::config::Settings;
use crate::error::{Error, Result};

#[derive(Debug, Subcommand)]
pub enum BatteryCommand {
    /// Predicted runtime per power mode and whether the configured mode meets the requirement.
    Budget(BudgetArgs),
    /// Measure the Jetson's input power (INA3221 VDD_IN over SSH, or a tegrastats log) and
    /// predict the runtime on the kit's pack.
    Measure(MeasureArgs),
}

#[derive(Debug, Args)]
pub struct MeasureArgs {
    #[command(flatten)]
    pub kit: KitArgs,
    /// Read this tegrastats log instead of sampling a Jetson (JetPack 5/6 `VDD_IN` or older
    /// `POM_5V_IN` lines).
    #[arg(long, value_name = "FILE")]
    pub tegrastats: Option<PathBuf>,
    /// Milliseconds between the log's lines when they carry no time stamp (tegrastats --interval).
    #[arg(long, default_value_t = 1000, value_name = "MS")]
    pub interval_ms: u64,
    /// How long to sample the Jetson.
    #[arg(long, default_value_t = 60, value_name = "SECONDS")]
    pub seconds: u64,
    /// Samples per second (at least 10 to see the load's peaks).
    #[arg(long, default_value_t = 10.0, value_name = "HZ")]
    pub rate_hz: f64,
    /// Minutes the worst case must last beyond the requirement.
    #[arg(long, default_value_t = 5.0, value_name = "MIN")]
    pub margin_min: f64,
    /// Exit 1 when the worst case does not last the requirement plus the margin.
    #[arg(long)]
    pub check: bool,
    /// Require the perception runtime to be running and processing all through the sampling
    /// (its status file read before and after), and report its rate next to the power.
    #[arg(long)]
    pub under_load: bool,
    /// Also draw the power trace and the predicted discharge into this SVG or PNG file.
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    pub plot: Option<PathBuf>,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

#[derive(Debug, Args)]
pub struct BudgetArgs {
    #[command(flatten)]
    pub kit: KitArgs,
    /// Exit 1 when the configured mode does not meet the required runtime.
    #[arg(long)]
    pub check: bool,
    /// The power mode to judge [default: jetson.configured_mode].
    #[arg(long, value_name = "NAME")]
    pub mode: Option<String>,
}

pub fn run(cmd: BatteryCommand, settings: &Settings, out: &Output) -> Result<()> {
    match cmd {
        BatteryCommand::Budget(args) => budget(args, out),
        BatteryCommand::Measure(args) => measure_cmd(args, settings, out),
    }
}

fn budget(args: BudgetArgs, out: &Output) -> Result<()> {
    let (kit, _) = args.kit.load()?;
    let b = crate::battery::budget(&kit, args.mode.as_deref()).map_err(Error::usage)?;
    out.record(&b);
    let (n, w, pack) = (&b.nominal, &b.worst, &kit.battery);
    let mut text = format!(
        "pack {} mAh x {:.1} V x {:.0} % usable: {:.1} Wh nominal, {:.1} Wh worst ({:.0} % of the label)\n\
         converter {:.0} % typical, {:.0} % worst; camera {:.1} W typical, {:.1} W peak; board extras +{:.1} W worst\n\n\
         {:<12} {:>9} {:>9} {:>9} {:>9}  {:<6} {}\n",
        pack.capacity_mah,
        pack.nominal_v(),
        pack.usable_dod * 100.0,
        n.usable_energy_wh,
        w.usable_energy_wh,
        pack.capacity_worst_fraction * 100.0,
        n.converter_efficiency * 100.0,
        w.converter_efficiency * 100.0,
        n.camera_power_w,
        w.camera_power_w,
        w.extras_w,
        "mode",
        "nominal W",
        "min",
        "worst W",
        "min",
        "lasts",
        "pack for the worst case"
    );
    for m in &b.modes {
        text.push_str(&format!(
            "{:<12} {:>9.1} {:>9.0} {:>9.1} {:>9.0}  {:<6} {:.0} mAh{}\n",
            m.name,
            m.nominal.power_w,
            m.nominal.runtime_min,
            m.worst.power_w,
            m.worst.runtime_min,
            if m.meets_requirement { "yes" } else { "no" },
            m.min_capacity_mah,
            if m.name == b.configured_mode { "  <- configured" } else { "" }
        ));
    }
    let verdict = verdict(&b);
    text.push_str(&format!(
        "\n{} mode: {:.0} min nominal, {:.0} min worst case: {verdict}",
        b.configured_mode, b.nominal_runtime_min, b.worst_runtime_min
    ));
    out.text(text);
    if args.check && !b.meets_requirement {
        return Err(Error::CheckFailed(format!(
            "{} mode runs {:.0} min in the worst case, less than the required {:.0} min: {verdict}",
            b.configured_mode, b.worst_runtime_min, b.required_min
        )));
    }
    Ok(())
}

/// Whether the configured mode lasts, and what would when it does not.
fn verdict(b: &crate::battery::Budget) -> String {
    if b.meets_requirement {
        return format!("holds the {:.0} min requirement", b.required_min);
    }
    let need = b.modes.iter().find(|m| m.name == b.configured_mode).map(|m| m.min_capacity_mah).unwrap_or(0.0);
    let modes = if b.modes_meeting_requirement.is_empty() {
        "no mode does".to_string()
    } else {
        format!("{} does (jetson.configured_mode)", b.modes_meeting_requirement.join(", "))
    };
    format!(
        "does NOT hold the {:.0} min requirement in the worst case; {modes}, or a pack of at least {need:.0} mAh",
        b.required_min
    )
}

/// The runtime's status now, fresh by the device's clock; refused (with the fix) otherwise.
fn runtime_status(t: &mut dyn crate::remote::Target) -> Result<crate::doctor::status::RuntimeStatus> {
    use crate::doctor::status::{SERVICE, STATUS_PATH};
    let refuse = |why: String| Error::runtime("battery measure --under-load", why).with_hint(load::start_hint());
    let state = t.run(&["systemctl", "is-active", SERVICE])?.stdout_str();
    if state != "active" {
        return Err(refuse(format!("{SERVICE} is {}", if state.is_empty() { "unknown" } else { &state })));
    }
    let text = t.read_text(STATUS_PATH)?;
    let now = t.run(&["date", "+%s.%N"])?.stdout_str().parse::<f64>().unwrap_or(f64::NAN);
    load::fresh(text.as_deref(), now).map_err(refuse)
}

/// The samples of a tegrastats log or of the Jetson's INA3221, where they came from, and the
/// runtime's load during the sampling (`--under-load`).
fn samples(
    args: &MeasureArgs,
    settings: &Settings,
    out: &Output,
) -> Result<(Vec<measure::Sample>, String, Option<load::Load>)> {
    if args.under_load && args.tegrastats.is_some() {
        return Err(Error::usage("--under-load samples a Jetson; a tegrastats log does not say what ran")
            .with_hint("give --host instead of --tegrastats"));
    }
    if let Some(path) = &args.tegrastats {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let (s, skipped) = measure::parse_tegrastats(&text, args.interval_ms as f64 / 1000.0);
        if skipped > 0 {
            eprintln!("warning: {skipped} line(s) of {} have no VDD_IN or POM_5V_IN field", path.display());
        }
        return Ok((s, format!("tegrastats log {}", path.display()), None));
    }
    if args.connect.hosts.len() != 1 {
        return Err(
            Error::usage("battery measure samples one Jetson").with_hint("give one --host, or --tegrastats FILE")
        );
    }
    if !(1.0..=100.0).contains(&args.rate_hz) || args.seconds == 0 {
        return Err(Error::usage("--rate-hz must be 1 to 100 and --seconds at least 1"));
    }
    let (name, connect) = args.connect.targets(settings)?.remove(0);
    let mut t = connect()?;
    let src = crate::battery::sampler::locate(t.as_mut())?;
    let (dir, ch) = (src.rail_dir.clone(), src.channel);
    let before = if args.under_load { Some(runtime_status(t.as_mut())?) } else { None };
    let count = (args.seconds as f64 * args.rate_hz).round().max(2.0) as u32;
    if !out.json {
        eprintln!(
            "sampling {} channel {ch} ({}) on {name}: {count} samples over {} s",
            crate::battery::sampler::RAIL,
            dir,
            args.seconds
        );
    }
    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    let text = crate::battery::sampler::sample(t.as_mut(), &src, count, period, &mut |_| {})?;
    let load = match before {
        Some(before) => {
            let after = runtime_status(t.as_mut())?;
            let l = load::between(&before, &after).map_err(|why| {
                Error::runtime("battery measure --under-load", format!("{why}: the power was not measured under load"))
                    .with_hint(load::start_hint())
            })?;
            Some(l)
        }
        None => None,
    };
    Ok((measure::parse_sampler(&text), format!("{name}: {dir} channel {ch}"), load))
}

fn measure_cmd(args: MeasureArgs, settings: &Settings, out: &Output) -> Result<()> {
    let (kit, _) = args.kit.load()?;
    let (samples, source, load) = samples(&args, settings, out)?;
    let Some(stats) = measure::summarise(&samples) else {
        return Err(Error::usage(format!("no power samples in {source}"))
            .with_hint("a tegrastats log needs VDD_IN (or POM_5V_IN) fields"));
    };
    let p = measure::predict(&kit, &stats, args.margin_min);
    let throttles = measure::throttles(&samples);
    out.record(&serde_json::json!({
        "event": "battery_measure", "source": source, "stats": stats, "prediction": p, "load": load, "throttles": throttles,
    }));
    out.text(measure_text(&source, args.tegrastats.is_none(), &stats, &p, &throttles));
    if let Some(l) = &load {
        out.text(format!(
            "under load: pepper-kit run on {} processed {} frames in {:.1} s ({:.1} Hz; it reported {:.1} Hz before, {:.1} Hz after)",
            l.provider, l.frames, l.seconds, l.counted_hz, l.processed_hz_before, l.processed_hz_after
        ));
    }
    if let Some(path) = &args.plot {
        let plot_error = |e: String| Error::runtime(format!("--plot {}", path.display()), e);
        let extension = path.extension().and_then(|e| e.to_str());
        if !matches!(extension, Some("svg" | "png")) {
            return Err(Error::usage(format!("--plot {}: SVG or PNG are drawn", path.display()))
                .with_hint("name the file FILE.svg or FILE.png"));
        }
        let font_path = std::path::Path::new(crate::battery::plot::FONT);
        let font = std::fs::read(font_path).map_err(|e| {
            Error::io(font_path, e)
                .with_hint("the plot's text is set in DejaVu Sans: apt-get install fonts-dejavu-core")
        })?;
        let font: &'static [u8] = Box::leak(font.into_boxed_slice());
        if extension == Some("svg") {
            let svg = crate::battery::plot::svg(&samples, &stats, &p, font).map_err(plot_error)?;
            super::output::write_text_atomic(path, &svg)?;
        } else {
            let img = crate::battery::plot::png(&samples, &stats, &p, font).map_err(plot_error)?;
            super::images::write_atomic(&img, path)?;
        }
        out.record(&serde_json::json!({"event": "plot", "path": path}));
        out.text(format!("plot: {}", path.display()));
    }
    if args.check && !p.passes {
        return Err(Error::CheckFailed(match &p.throttled {
            Some(why) => format!("the measurement does not count: {why}"),
            None => format!(
                "the measured load runs {:.0} min in the worst case, less than the required {:.0} min + {:.0} min margin",
                p.worst_runtime_min, p.required_min, p.margin_min
            ),
        }));
    }
    Ok(())
}

/// Throttling moments listed in the text (all of them are in the JSON).
const THROTTLES_SHOWN: usize = 5;

/// The report; `from_device`: sampled on a Jetson (whose kernel may count throttling), not
/// read from a tegrastats log.
fn measure_text(source: &str, from_device: bool, s: &Stats, p: &Prediction, throttles: &[measure::Throttle]) -> String {
    let mut t = format!(
        "{source}: {} samples over {:.1} s ({:.1} Hz)\n{}: mean {:.2} W, p95 {:.2} W, max {:.2} W, min {:.2} W{}\n",
        s.samples,
        s.seconds,
        s.rate_hz,
        crate::battery::sampler::RAIL,
        s.mean_w,
        s.p95_w,
        s.max_w,
        s.min_w,
        s.min_v.map(|v| format!(", lowest {v:.2} V")).unwrap_or_default()
    );
    if s.crit_alarms + s.warn_alarms > 0 {
        t += &format!(
            "current alerts: critical in {} and warning in {} of the samples (over-current throttling)\n",
            s.crit_alarms, s.warn_alarms
        );
    }
    if let Some(u) = &p.under_voltage {
        t += &format!("under-voltage: {u}\n");
    }
    if from_device && s.oc_events.is_none() {
        t += &format!(
            "throttling: not counted (no `{}` hwmon: this kernel lacks NVIDIA's over-current event driver)\n",
            crate::battery::sampler::OC_HWMON
        );
    }
    for th in throttles.iter().take(THROTTLES_SHOWN) {
        t += &format!(
            "  throttled at {:.1} s: OC{} +{} at {:.2} W{}\n",
            th.t_s,
            th.counter,
            th.events,
            th.power_w,
            th.volts.map(|v| format!(", {v:.2} V")).unwrap_or_default()
        );
    }
    if throttles.len() > THROTTLES_SHOWN {
        t += &format!("  ... {} more (--json lists them all)\n", throttles.len() - THROTTLES_SHOWN);
    }
    if let Some(th) = &p.throttled {
        t += &format!("throttling: {th}\n");
    }
    for a in &p.added {
        t += &format!("  + {:.1} W nominal, {:.1} W worst: {} (not measured)\n", a.nominal_w, a.worst_w, a.what);
    }
    t += &format!(
        "load {:.1} W nominal, {:.1} W worst: {:.0} min nominal, {:.0} min worst case; required {:.0} min + {:.0} min margin: {}",
        p.nominal_load_w,
        p.worst_load_w,
        p.nominal_runtime_min,
        p.worst_runtime_min,
        p.required_min,
        p.margin_min,
        if p.passes { "passes" } else { "FAILS" }
    );
    t
}
