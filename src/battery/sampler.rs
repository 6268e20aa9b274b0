//! Sampling the Jetson's INA3221 over SSH: the VDD_IN channel is found by its label
//! (`/sys/bus/i2c/drivers/ina3221/*/hwmon/hwmon*/inN_label`; the bus address and hwmon number
//! differ between modules and L4T releases, hardware-facts.md), then one long-running shell
//! loop on the Jetson prints a line per sample (`EPOCH_S mV mA CRIT WARN OC1 OC2 OC3`), so the
//! rate is not bounded by SSH round trips. Reading hwmon files needs no root.
//!
//! `OC1`-`OC3` are the module's over-current throttling event counters since boot, where the
//! L4T kernel has NVIDIA's Tegra234 over-current event driver (`tegra234-oc-event`): a hwmon
//! named `soctherm_oc` with `oc{1,2,3}_event_cnt` and `oc{1,2,3}_throt_en`, read from the BPMP
//! firmware. Without it they are `-`.

use std::time::Duration;

use crate::error::{Error, Result};
use crate::remote::{RunOptions, Target};

/// The label of the module's input rail.
pub const RAIL: &str = "VDD_IN";

/// The hwmon name of the over-current event counters.
pub const OC_HWMON: &str = "soctherm_oc";

/// Where the labels are looked for: the ina3221 driver's devices, then any hwmon; and every
/// hwmon's name (for [`OC_HWMON`]).
const LABELS: &str = "for f in /sys/bus/i2c/drivers/ina3221/*/hwmon/hwmon*/in*_label /sys/class/hwmon/hwmon*/in*_label \
     /sys/class/hwmon/hwmon*/name; do \
     [ -r \"$f\" ] && printf '%s\\t%s\\n' \"$f\" \"$(cat \"$f\")\"; done; true";

/// The sampler: `sh -c SAMPLER sample DIR CHANNEL COUNT PERIOD_S OC_DIR` (`OC_DIR` `-` when
/// there are no over-current counters).
const SAMPLER: &str = "d=$1 ch=$2 n=$3 p=$4 oc=$5 i=0
while [ \"$i\" -lt \"$n\" ]; do
  read -r v < \"$d/in${ch}_input\" && read -r c < \"$d/curr${ch}_input\" || exit 3
  a=0; [ -r \"$d/curr${ch}_crit_alarm\" ] && read -r a < \"$d/curr${ch}_crit_alarm\"
  w=0; [ -r \"$d/curr${ch}_max_alarm\" ] && read -r w < \"$d/curr${ch}_max_alarm\"
  e=''; for k in 1 2 3; do x=-; [ -r \"$oc/oc${k}_event_cnt\" ] && read -r x < \"$oc/oc${k}_event_cnt\"; e=\"$e $x\"; done
  echo \"$(date +%s.%N) $v $c $a $w$e\"
  i=$((i+1))
  if [ \"$i\" -lt \"$n\" ]; then sleep \"$p\"; fi
done";

/// The folder and channel of `rail` in `find`'s output (`PATH\tLABEL` lines).
pub fn find_rail(listing: &str, rail: &str) -> Option<(String, u32)> {
    listing.lines().find_map(|l| {
        let (path, label) = l.split_once('\t')?;
        if label.trim() != rail {
            return None;
        }
        let (dir, file) = path.rsplit_once('/')?;
        let ch = file.strip_prefix("in")?.strip_suffix("_label")?.parse().ok()?;
        Some((dir.to_string(), ch))
    })
}

/// The folder of the hwmon named [`OC_HWMON`] in `find`'s output.
pub fn find_oc_counters(listing: &str) -> Option<String> {
    listing.lines().find_map(|l| {
        let (path, name) = l.split_once('\t')?;
        let dir = path.strip_suffix("/name")?;
        (name.trim() == OC_HWMON).then(|| dir.to_string())
    })
}

/// Where the sampler reads on `t`.
#[derive(Clone, Debug, PartialEq)]
pub struct Sources {
    /// The INA3221's hwmon folder and the rail's channel.
    pub rail_dir: String,
    pub channel: u32,
    /// The over-current event counters' hwmon folder, when the kernel has them.
    pub oc_dir: Option<String>,
}

/// Finds the rail (and the over-current counters) on `t`.
pub fn locate(t: &mut dyn Target) -> Result<Sources> {
    let out = t.run(&["sh", "-c", LABELS])?;
    let listing = String::from_utf8_lossy(&out.stdout);
    let oc_dir = find_oc_counters(&listing);
    let found = find_rail(&listing, RAIL).map(|(rail_dir, channel)| Sources { rail_dir, channel, oc_dir });
    found.ok_or_else(|| {
        Error::runtime(
            "battery measure",
            format!("{} has no INA3221 channel labelled {RAIL} (no ina3221 hwmon in sysfs)", t.name()),
        )
        .with_hint("is it a Jetson Orin? Otherwise log `tegrastats` on it and use --tegrastats FILE")
    })
}

/// The over-current event counters OC1-OC3 on `t` now (since boot), or `None` when its kernel
/// has no [`OC_HWMON`].
pub fn oc_counters(t: &mut dyn Target) -> Result<Option<[u64; 3]>> {
    let out = t.run(&["sh", "-c", LABELS])?;
    let Some(dir) = find_oc_counters(&String::from_utf8_lossy(&out.stdout)) else { return Ok(None) };
    let mut counts = [0; 3];
    for (i, count) in counts.iter_mut().enumerate() {
        let file = format!("{dir}/oc{}_event_cnt", i + 1);
        let text = t.read_text(&file)?.unwrap_or_default();
        *count = text.trim().parse().map_err(|_| {
            Error::runtime("over-current counters", format!("{} on {}: {text:?} is not a count", file, t.name()))
        })?;
    }
    Ok(Some(counts))
}

/// Samples the rail (and the over-current counters) of `src` `count` times, `period` apart, in
/// one command; `progress` gets each line as it arrives. Returns the sampler's output.
pub fn sample(
    t: &mut dyn Target,
    src: &Sources,
    count: u32,
    period: Duration,
    progress: &mut dyn FnMut(&str),
) -> Result<String> {
    let argv: Vec<String> = ["sh", "-c", SAMPLER, "sample", &src.rail_dir].iter().map(|s| s.to_string()).collect();
    let mut argv = argv;
    argv.extend([
        src.channel.to_string(),
        count.to_string(),
        format!("{:.3}", period.as_secs_f64()),
        src.oc_dir.clone().unwrap_or_else(|| "-".into()),
    ]);
    let mut on_output = |_: crate::remote::StreamKind, chunk: &[u8]| {
        if let Some(l) = String::from_utf8_lossy(chunk).lines().rfind(|l| !l.trim().is_empty()) {
            progress(l);
        }
    };
    let limit = period * count + Duration::from_secs(60);
    let out = t.exec(&argv, RunOptions { timeout: Some(limit), stdin: None, on_output: Some(&mut on_output) })?;
    if !out.success() {
        return Err(Error::runtime(
            "battery measure",
            format!("the sampler on {} stopped (status {}): {}", t.name(), out.status, out.tail(3)),
        ));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rail_is_found_by_its_label_not_its_number() {
        let listing = "/sys/bus/i2c/drivers/ina3221/1-0040/hwmon/hwmon3/in1_label\tVDD_IN\n\
                       /sys/bus/i2c/drivers/ina3221/1-0040/hwmon/hwmon3/in2_label\tVDD_CPU_GPU_CV\n";
        assert_eq!(find_rail(listing, "VDD_IN"), Some(("/sys/bus/i2c/drivers/ina3221/1-0040/hwmon/hwmon3".into(), 1)));
        assert_eq!(find_rail(listing, "VDD_CPU_GPU_CV").map(|r| r.1), Some(2));
        assert_eq!(find_rail(listing, "VDD_SOC"), None);
        assert_eq!(find_rail("", "VDD_IN"), None);
    }

    #[test]
    fn the_over_current_counters_are_found_by_their_hwmon_name() {
        let listing = "/sys/class/hwmon/hwmon0/name\tina3221\n/sys/class/hwmon/hwmon5/name\tsoctherm_oc\n\
                       /sys/class/hwmon/hwmon6/name\tcpu_thermal\n";
        assert_eq!(find_oc_counters(listing), Some("/sys/class/hwmon/hwmon5".into()));
        assert_eq!(find_oc_counters("/sys/class/hwmon/hwmon0/name\tina3221\n"), None);
        // A label that happens to read soctherm_oc is not a hwmon's name.
        assert_eq!(find_oc_counters("/sys/class/hwmon/hwmon0/in1_label\tsoctherm_oc\n"), None);
    }
}
