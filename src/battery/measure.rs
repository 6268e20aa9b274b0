//! `battery measure`: the Jetson's measured input power turned into a runtime prediction.
//! Pure functions over samples: the lines of the on-device sampler ([`parse_sampler_line`]) or
//! of a tegrastats log ([`parse_tegrastats`]), their statistics ([`summarise`]), and the
//! prediction on the kit's pack ([`predict`]) with what the module's VDD_IN rail does not see
//! added from the kit description, each marked as such.
//!
//! VDD_IN is the INA3221's channel at the module's input (hardware-facts.md): the carrier
//! board (USB hub, Ethernet, SSD, Wi-Fi, fan), the camera on its USB port and the DC-DC
//! converter's loss are outside it.

use serde::Serialize;

use crate::kit::Kit;

/// One reading of the module's input rail.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Sample {
    /// Seconds since the first sample.
    pub t_s: f64,
    pub power_w: f64,
    /// The rail's voltage, when the source gives it (the INA3221 does, tegrastats does not).
    pub volts: Option<f64>,
    /// The INA3221's critical and warning current alerts on this channel at that moment
    /// (`currN_crit_alarm`, `currN_max_alarm`): what trips the module's over-current throttling.
    pub crit_alarm: bool,
    pub warn_alarm: bool,
    /// The module's over-current throttling event counters OC1-OC3 since boot
    /// (`soctherm_oc`'s `ocN_event_cnt`), when the kernel has them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub oc_events: Option<[u64; 3]>,
}

/// A line of the on-device sampler: `EPOCH_S MILLIVOLTS MILLIAMPS CRIT WARN OC1 OC2 OC3` (the
/// counters `-` when missing).
pub fn parse_sampler_line(line: &str) -> Option<(f64, Sample)> {
    let f: Vec<&str> = line.split_whitespace().collect();
    let [t, mv, ma, crit, warn, oc1, oc2, oc3] = f[..] else { return None };
    let (t, mv, ma): (f64, f64, f64) = (t.parse().ok()?, mv.parse().ok()?, ma.parse().ok()?);
    let oc_events = [oc1, oc2, oc3].map(|c| c.parse::<u64>().ok());
    let oc_events = match oc_events {
        [Some(a), Some(b), Some(c)] => Some([a, b, c]),
        _ => None,
    };
    Some((
        t,
        Sample {
            t_s: 0.0,
            power_w: mv * ma / 1e6,
            volts: Some(mv / 1000.0),
            crit_alarm: crit.trim() == "1",
            warn_alarm: warn.trim() == "1",
            oc_events,
        },
    ))
}

/// A moment the module throttled: an over-current event counter went up between two samples.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Throttle {
    pub t_s: f64,
    /// 1, 2 or 3: the counter `ocN_event_cnt`.
    pub counter: usize,
    pub events: u64,
    /// The rail at that sample.
    pub power_w: f64,
    pub volts: Option<f64>,
}

/// The throttling moments in `samples`, with the power and voltage of the sample that saw them.
pub fn throttles(samples: &[Sample]) -> Vec<Throttle> {
    let mut out = Vec::new();
    for w in samples.windows(2) {
        let (Some(a), Some(b)) = (w[0].oc_events, w[1].oc_events) else { continue };
        for i in 0..3 {
            // A counter that goes down was reset (a reboot between samples cannot happen in
            // one command, but a driver reload can): no events counted.
            if b[i] > a[i] {
                out.push(Throttle {
                    t_s: w[1].t_s,
                    counter: i + 1,
                    events: b[i] - a[i],
                    power_w: w[1].power_w,
                    volts: w[1].volts,
                });
            }
        }
    }
    out
}

/// The sampler's lines as samples, timed from the first.
pub fn parse_sampler(text: &str) -> Vec<Sample> {
    let parsed: Vec<(f64, Sample)> = text.lines().filter_map(parse_sampler_line).collect();
    let t0 = parsed.first().map_or(0.0, |(t, _)| *t);
    parsed.into_iter().map(|(t, s)| Sample { t_s: t - t0, ..s }).collect()
}

/// The module input power of one tegrastats line in W: `VDD_IN 5704mW/5704mW` (JetPack 5 and
/// 6, Orin) or `POM_5V_IN 1234/1234` (older Jetsons, mW without a unit); the instant value.
pub fn tegrastats_power_w(line: &str) -> Option<f64> {
    let words: Vec<&str> = line.split_whitespace().collect();
    let i = words.iter().position(|w| *w == "VDD_IN" || *w == "POM_5V_IN")?;
    let instant = words.get(i + 1)?.split('/').next()?.trim_end_matches("mW");
    Some(instant.parse::<f64>().ok()? / 1000.0)
}

/// The `MM-DD-YYYY HH:MM:SS` stamp tegrastats (JetPack 5 and later) starts its lines with, as
/// seconds of the day.
fn tegrastats_seconds(line: &str) -> Option<f64> {
    let mut w = line.split_whitespace();
    let (date, time) = (w.next()?, w.next()?);
    if date.len() != 10 || date.as_bytes()[2] != b'-' {
        return None;
    }
    let hms: Vec<f64> = time.split(':').map(|p| p.parse().ok()).collect::<Option<_>>()?;
    let [h, m, s] = hms[..] else { return None };
    Some(h * 3600.0 + m * 60.0 + s)
}

/// A tegrastats log as samples: timed by its stamps when every line has one, else by
/// `interval_s` (tegrastats' `--interval`, 1 s by default). Lines without a power field are
/// skipped; their count is returned too.
pub fn parse_tegrastats(text: &str, interval_s: f64) -> (Vec<Sample>, usize) {
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let mut out = Vec::new();
    let mut skipped = 0;
    let stamps: Vec<Option<f64>> = lines.iter().map(|l| tegrastats_seconds(l)).collect();
    let stamped = stamps.iter().all(Option::is_some);
    let t0 = stamps.first().copied().flatten().unwrap_or(0.0);
    for (i, l) in lines.iter().enumerate() {
        let Some(power_w) = tegrastats_power_w(l) else {
            skipped += 1;
            continue;
        };
        // A log across midnight: the stamps wrap at 86400 s.
        let t = if stamped { (stamps[i].unwrap_or(0.0) - t0).rem_euclid(86400.0) } else { i as f64 * interval_s };
        out.push(Sample { t_s: t, power_w, volts: None, crit_alarm: false, warn_alarm: false, oc_events: None });
    }
    (out, skipped)
}

/// What the samples say.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Stats {
    pub samples: usize,
    pub seconds: f64,
    /// Samples per second actually achieved.
    pub rate_hz: f64,
    pub mean_w: f64,
    pub p95_w: f64,
    pub max_w: f64,
    pub min_w: f64,
    /// The lowest rail voltage seen (INA3221 only).
    pub min_v: Option<f64>,
    /// Samples with the critical / warning current alert raised.
    pub crit_alarms: usize,
    pub warn_alarms: usize,
    /// Over-current throttling events OC1-OC3 during the sampling; `None` when not counted (a
    /// tegrastats log, or a kernel without `soctherm_oc`).
    pub oc_events: Option<[u64; 3]>,
    /// The lowest rail voltage at a sample that saw a throttling event.
    pub throttle_min_v: Option<f64>,
}

/// The `p`-th percentile (0-100) of sorted `v`, by the nearest-rank method.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = (p / 100.0 * sorted.len() as f64).ceil().max(1.0) as usize;
    sorted[rank.min(sorted.len()) - 1]
}

/// Statistics of `samples` (at least one).
pub fn summarise(samples: &[Sample]) -> Option<Stats> {
    let n = samples.len();
    if n == 0 {
        return None;
    }
    let mut w: Vec<f64> = samples.iter().map(|s| s.power_w).collect();
    w.sort_by(f64::total_cmp);
    let seconds = samples.last().map_or(0.0, |s| s.t_s) - samples[0].t_s;
    let throttled = throttles(samples);
    Some(Stats {
        samples: n,
        seconds,
        rate_hz: if seconds > 0.0 { (n - 1) as f64 / seconds } else { 0.0 },
        mean_w: w.iter().sum::<f64>() / n as f64,
        p95_w: percentile(&w, 95.0),
        max_w: w[n - 1],
        min_w: w[0],
        min_v: samples.iter().filter_map(|s| s.volts).min_by(f64::total_cmp),
        crit_alarms: samples.iter().filter(|s| s.crit_alarm).count(),
        warn_alarms: samples.iter().filter(|s| s.warn_alarm).count(),
        oc_events: samples.iter().all(|s| s.oc_events.is_some()).then(|| {
            throttled.iter().fold([0; 3], |mut acc, t| {
                acc[t.counter - 1] += t.events;
                acc
            })
        }),
        throttle_min_v: throttled.iter().filter_map(|t| t.volts).min_by(f64::total_cmp),
    })
}

/// A load the rail does not see, added from the kit description.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Added {
    pub what: String,
    pub nominal_w: f64,
    pub worst_w: f64,
    /// From the kit description (an estimate there), not measured.
    pub from_kit: bool,
}

/// The runtime the measurement predicts on the kit's pack.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Prediction {
    /// The measured mean (nominal) and p95 (worst) with the added loads, at the converter's output.
    pub nominal_load_w: f64,
    pub worst_load_w: f64,
    pub added: Vec<Added>,
    pub nominal_runtime_min: f64,
    pub worst_runtime_min: f64,
    pub required_min: f64,
    pub margin_min: f64,
    /// The worst case lasts the required minutes plus the margin.
    pub passes: bool,
    /// The module throttled while it was sampled (over-current events): the measured power is
    /// then below what the load asks for, and the check fails. Says whether VDD_IN sagged at
    /// those moments (the supply or its cable) or held (the load over the power mode's limit).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub throttled: Option<String>,
    /// The pack voltage never reaches the Jetson: a sagging VDD_IN is the converter's output
    /// (or the cable) dropping, with the rail's minimum and the converter's set voltage.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub under_voltage: Option<String>,
}

/// A VDD_IN below this fraction of the converter's output voltage counts as a sag.
pub const SAG_FRACTION: f64 = 0.9;

/// The prediction of `stats` on `kit`'s pack: nominal = the measured mean, the camera's typical
/// draw, the converter's typical efficiency and the labelled capacity; worst = the p95, the
/// camera's peak, the board extras, the converter's worst efficiency and the worst pack.
pub fn predict(kit: &Kit, stats: &Stats, margin_min: f64) -> Prediction {
    let added = vec![
        Added {
            what: "camera on the carrier's USB (kit: camera.power_w_typical / power_w_peak)".into(),
            nominal_w: kit.camera.power_w_typical,
            worst_w: kit.camera.power_w_peak,
            from_kit: true,
        },
        Added {
            what: "carrier board, SSD, Wi-Fi and fan (kit: jetson.extras_worst_w)".into(),
            nominal_w: kit.jetson.extras_worst_w,
            worst_w: kit.jetson.extras_worst_w,
            from_kit: true,
        },
    ];
    let nominal_load_w = stats.mean_w + added.iter().map(|a| a.nominal_w).sum::<f64>();
    let worst_load_w = stats.p95_w + added.iter().map(|a| a.worst_w).sum::<f64>();
    let b = &kit.battery;
    let energy = super::usable_energy_wh(b.capacity_mah, b.nominal_v(), b.usable_dod);
    let worst_energy = super::usable_energy_wh(b.capacity_mah * b.capacity_worst_fraction, b.nominal_v(), b.usable_dod);
    let nominal_runtime_min = super::runtime_min(energy, nominal_load_w, kit.dcdc.efficiency);
    let worst_runtime_min = super::runtime_min(worst_energy, worst_load_w, kit.dcdc.efficiency_worst);
    let required_min = kit.required_runtime_min;
    let under_voltage = stats.min_v.filter(|&v| v < kit.dcdc.output_v * SAG_FRACTION).map(|v| {
        format!(
            "VDD_IN fell to {v:.2} V with the converter set to {:.1} V: a long or thin cable, or the converter at its limit \
             (the INA3221 then also sees more current for the same power)",
            kit.dcdc.output_v
        )
    });
    let sag = kit.dcdc.output_v * SAG_FRACTION;
    let throttled = stats.oc_events.filter(|e| e.iter().sum::<u64>() > 0).map(|[oc1, oc2, oc3]| {
        let cause = match stats.throttle_min_v {
            Some(v) if v < sag => format!(
                "VDD_IN was down to {v:.2} V when it did: the supply or its cable, not the load (a sagging input \
                 draws more current for the same power, which looks like over-current)"
            ),
            _ => "VDD_IN held up: the load is over the power mode's current limit (choose a lower mode)".to_string(),
        };
        format!(
            "the module throttled while sampled (over-current events OC1 {oc1}, OC2 {oc2}, OC3 {oc3}), so it drew less \
             than the load asks for; {cause}"
        )
    });
    Prediction {
        nominal_load_w,
        worst_load_w,
        added,
        nominal_runtime_min,
        worst_runtime_min,
        required_min,
        margin_min,
        passes: worst_runtime_min >= required_min + margin_min && throttled.is_none(),
        throttled,
        under_voltage,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tegrastats_lines_of_both_generations() {
        // hardware-facts.md's real JetPack 6 line, and an older Jetson's field.
        let jp6 = "11-30-2025 13:26:01 RAM 2461/7620MB (lfb 3x2MB) SWAP 1243/3810MB (cached 5MB) CPU [19%@729,14%@729] \
                   GR3D_FREQ 0%@[305] VDD_IN 5704mW/5704mW VDD_CPU_GPU_CV 831mW/831mW VDD_SOC 1624mW/1624mW";
        assert_eq!(tegrastats_power_w(jp6), Some(5.704));
        assert_eq!(tegrastats_power_w("RAM 1/2MB GR3D_FREQ 0%@76 POM_5V_IN 2341/2411 POM_5V_GPU 0/0"), Some(2.341));
        assert_eq!(tegrastats_power_w("RAM 1/2MB"), None);
        assert_eq!(tegrastats_seconds(jp6), Some(13.0 * 3600.0 + 26.0 * 60.0 + 1.0));
    }

    #[test]
    fn percentiles_by_nearest_rank() {
        let v: Vec<f64> = (1..=20).map(f64::from).collect();
        assert_eq!(percentile(&v, 95.0), 19.0);
        assert_eq!(percentile(&v, 100.0), 20.0);
        assert_eq!(percentile(&v, 0.0), 1.0);
        assert_eq!(percentile(&[4.0], 95.0), 4.0);
    }

    #[test]
    fn sampler_lines() {
        let (t, s) = parse_sampler_line("1765000000.250000000 19008 420 0 1 - - -").unwrap();
        assert_eq!(t, 1765000000.25);
        assert!((s.power_w - 7.98336).abs() < 1e-9 && s.volts == Some(19.008) && !s.crit_alarm && s.warn_alarm);
        assert_eq!(s.oc_events, None);
        assert_eq!(parse_sampler_line("1765000000.25 19008 420 0 0 3 0 12").unwrap().1.oc_events, Some([3, 0, 12]));
        assert!(parse_sampler_line("1765000000.25 19008 oops 0 0 - - -").is_none());
        assert!(parse_sampler_line("1765000000.25 19008 420 0 0").is_none());
    }

    #[test]
    fn throttling_is_counted_between_samples_with_the_power_at_that_moment() {
        let line =
            |t: f64, mv: u32, ma: u32, oc: &str| parse_sampler_line(&format!("{t} {mv} {ma} 0 0 {oc}")).unwrap().1;
        let mut samples = vec![
            line(0.0, 19000, 400, "5 1 9"),
            line(0.1, 19000, 400, "5 1 9"),
            line(0.2, 16000, 700, "7 2 9"),
            // A counter reset (the driver reloaded) counts nothing.
            line(0.3, 19000, 400, "0 2 9"),
        ];
        for (i, s) in samples.iter_mut().enumerate() {
            s.t_s = i as f64 * 0.1;
        }
        let th = throttles(&samples);
        assert_eq!(th.iter().map(|t| (t.counter, t.events)).collect::<Vec<_>>(), [(1, 2), (2, 1)]);
        assert!((th[0].power_w - 11.2).abs() < 1e-9 && th[0].volts == Some(16.0) && th[0].t_s == 0.2);
        let st = summarise(&samples).unwrap();
        assert_eq!((st.oc_events, st.throttle_min_v), (Some([2, 1, 0]), Some(16.0)));
        // One sample without the counters: not counted at all.
        samples[1].oc_events = None;
        assert_eq!(summarise(&samples).unwrap().oc_events, None);
    }
}
