//! Facts about a target, gathered before planning: is it a Jetson (`/etc/nv_tegra_release`,
//! the device-tree model), L4T and JetPack, Ubuntu, TensorRT, CUDA, architecture, power mode
//! (`nvpmodel -q`, `/etc/nvpmodel.conf`), disk, memory and swap, installed packages, and the
//! RealSense cameras on USB with their link speed (sysfs `speed`, Mb/s).

use std::collections::BTreeMap;

use serde::Serialize;

use super::Target;
use crate::error::Result;

/// Everything provisioning decides from.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Facts {
    pub target: String,
    pub hostname: String,
    pub user: String,
    pub arch: String,
    pub kernel: String,
    /// `ID` of /etc/os-release (`ubuntu`, `debian`).
    pub os_id: String,
    /// `VERSION_ID` of /etc/os-release (`20.04`, `22.04`).
    pub os_version: String,
    pub os_name: String,
    pub jetson: Option<JetsonFacts>,
    pub tensorrt: Option<String>,
    pub cuda: Option<String>,
    /// Free bytes on `/`.
    pub disk_free_bytes: Option<u64>,
    pub mem_total_bytes: Option<u64>,
    pub swap_total_bytes: Option<u64>,
    /// Installed Debian packages and their versions.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub packages: BTreeMap<String, String>,
    pub realsense: Vec<UsbCamera>,
}

/// What only a Jetson has.
#[derive(Clone, Debug, Default, Serialize)]
pub struct JetsonFacts {
    /// The device-tree model (`NVIDIA Jetson Orin Nano Engineering Reference Developer Kit Super`).
    pub model: String,
    /// The L4T release, `36.4.3`.
    pub l4t: String,
    /// The JetPack release of that L4T, when known.
    pub jetpack: Option<String>,
    /// The power modes of /etc/nvpmodel.conf (id, name).
    pub power_modes: Vec<(u32, String)>,
    pub default_power_mode: Option<u32>,
    /// The current power mode, from `nvpmodel -q`.
    pub power_mode: Option<PowerMode>,
    /// The QSPI (UEFI) boot firmware, from `/sys/class/dmi/id/bios_version`.
    pub qspi_firmware: Option<QspiFirmware>,
}

impl JetsonFacts {
    /// The id of the power mode called `name` in /etc/nvpmodel.conf.
    pub fn mode_id(&self, name: &str) -> Option<u32> {
        self.power_modes.iter().find(|(_, n)| n == name).map(|(id, _)| *id)
    }
}

/// The version of the Jetson's QSPI (UEFI) boot firmware, as `bios_version` prints it: r36
/// firmware says `36.4.3-gcid-38968081` (`<branch>.<major>.<minor>-gcid-<build>`); r35
/// firmware says only the revision and the build, `5.0-35550185` for JetPack 5.1.3's 35.5.0
/// (`nvbootctrl dump-slots-info` shows "Current version: 35.5.0"; hardware-facts.md,
/// "Checked facts, second pass"). `major.minor.patch` is always the L4T release.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct QspiFirmware {
    /// The text as the firmware reports it.
    pub raw: String,
    pub major: u32,
    pub minor: u32,
    pub patch: u32,
}

impl QspiFirmware {
    /// `36.4.3`.
    pub fn version(&self) -> String {
        format!("{}.{}.{}", self.major, self.minor, self.patch)
    }
}

/// Where a running Jetson (and Linux on any machine with DMI) shows its firmware version.
pub const BIOS_VERSION_PATH: &str = "/sys/class/dmi/id/bios_version";

#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct PowerMode {
    pub id: u32,
    pub name: String,
}

/// A RealSense camera on USB.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct UsbCamera {
    pub product_id: String,
    pub product: String,
    pub serial: String,
    /// The link speed in Mb/s (5000 USB 3 Gen 1, 480 USB 2).
    pub speed_mbps: u32,
}

impl UsbCamera {
    pub fn usb3(&self) -> bool {
        self.speed_mbps >= 5000
    }
}

/// Intel's USB vendor id and the product ids of the D400 cameras the kit supports.
pub const INTEL_VENDOR: &str = "8086";
pub const REALSENSE_PRODUCTS: &[(&str, &str)] = &[("0b3a", "D435i"), ("0b07", "D435"), ("0b5c", "D455")];

/// L4T release to JetPack release (NVIDIA's release notes).
const JETPACK: &[(&str, &str)] = &[
    ("35.1.0", "5.0.2"),
    ("35.2.1", "5.1"),
    ("35.3.1", "5.1.1"),
    ("35.4.1", "5.1.2"),
    ("35.5.0", "5.1.3"),
    ("35.6.0", "5.1.4"),
    ("36.2.0", "6.0 DP"),
    ("36.3.0", "6.0"),
    ("36.4.0", "6.1"),
    ("36.4.3", "6.2"),
    ("36.4.4", "6.2.1"),
];

impl Facts {
    pub fn is_jetson(&self) -> bool {
        self.jetson.is_some()
    }

    /// The L4T major release (35 = JetPack 5, 36 = JetPack 6).
    pub fn l4t_major(&self) -> Option<u32> {
        self.jetson.as_ref().and_then(|j| j.l4t.split('.').next()?.parse().ok())
    }

    pub fn has_package(&self, name: &str) -> bool {
        self.packages.contains_key(name)
    }

    /// Gathers the facts of `target`.
    pub fn gather(t: &mut dyn Target) -> Result<Facts> {
        let mut f = Facts { target: t.name(), ..Default::default() };
        let line = |t: &mut dyn Target, argv: &[&str]| -> Result<Option<String>> {
            let o = t.run(argv)?;
            Ok(o.success().then(|| o.stdout_str()).filter(|s| !s.is_empty()))
        };
        f.hostname = line(&mut *t, &["hostname"])?.unwrap_or_default();
        f.user = line(&mut *t, &["id", "-un"])?.unwrap_or_default();
        f.arch = line(&mut *t, &["uname", "-m"])?.unwrap_or_default();
        f.kernel = line(&mut *t, &["uname", "-r"])?.unwrap_or_default();
        if let Some(os) = t.read_text("/etc/os-release")? {
            let kv = parse_os_release(&os);
            f.os_id = kv.get("ID").cloned().unwrap_or_default();
            f.os_version = kv.get("VERSION_ID").cloned().unwrap_or_default();
            f.os_name = kv.get("PRETTY_NAME").cloned().unwrap_or_default();
        }
        if let Some(rel) = t.read_text("/etc/nv_tegra_release")? {
            let model = match t.read_text("/proc/device-tree/model")? {
                Some(m) => Some(m),
                None => t.read_text("/sys/firmware/devicetree/base/model")?,
            };
            let mut j = JetsonFacts {
                model: model.map(|m| m.trim_end_matches('\0').trim().to_string()).unwrap_or_default(),
                l4t: parse_l4t(&rel).unwrap_or_default(),
                ..Default::default()
            };
            j.jetpack = jetpack_of(&j.l4t);
            if let Some(conf) = t.read_text("/etc/nvpmodel.conf")? {
                let (modes, default) = parse_nvpmodel_conf(&conf);
                j.power_modes = modes;
                j.default_power_mode = default;
            }
            let q = t.run(&["nvpmodel", "-q"]);
            if let Ok(q) = q.filter_ok() {
                j.power_mode = parse_nvpmodel_query(&String::from_utf8_lossy(&q.stdout));
            }
            j.qspi_firmware = t.read_text(BIOS_VERSION_PATH).ok().flatten().and_then(|v| parse_qspi_firmware(&v));
            f.jetson = Some(j);
        }
        let pk = t.run(&["dpkg-query", "-W", "-f", "${Package}\t${db:Status-Abbrev}\t${Version}\n"])?;
        if pk.success() {
            f.packages = parse_dpkg_list(&String::from_utf8_lossy(&pk.stdout));
        }
        f.tensorrt = ["tensorrt", "libnvinfer10", "libnvinfer8"].iter().find_map(|p| f.packages.get(*p).cloned());
        f.cuda = match t.read_text("/usr/local/cuda/version.json")? {
            Some(j) => serde_json::from_str::<serde_json::Value>(&j)
                .ok()
                .and_then(|v| v["cuda"]["version"].as_str().map(str::to_string)),
            None => f.packages.iter().find(|(k, _)| k.starts_with("cuda-runtime-")).map(|(_, v)| v.clone()),
        };
        if let Some(df) = line(&mut *t, &["df", "-B1", "--output=avail", "/"])? {
            f.disk_free_bytes = df.lines().last().and_then(|l| l.trim().parse().ok());
        }
        if let Some(mem) = t.read_text("/proc/meminfo")? {
            f.mem_total_bytes = meminfo(&mem, "MemTotal");
        }
        if let Some(sw) = line(&mut *t, &["swapon", "--show=SIZE", "--bytes", "--noheadings"])? {
            f.swap_total_bytes = Some(sw.lines().filter_map(|l| l.trim().parse::<u64>().ok()).sum());
        } else {
            f.swap_total_bytes = Some(0);
        }
        let usb = t.run(&["sh", "-c", USB_SCRIPT])?;
        f.realsense = parse_usb(&String::from_utf8_lossy(&usb.stdout));
        Ok(f)
    }

    /// Readable lines for `pepper-kit facts`.
    pub fn to_text(&self) -> String {
        let gib =
            |b: Option<u64>| b.map(|b| format!("{:.1} GiB", b as f64 / (1u64 << 30) as f64)).unwrap_or("?".into());
        let opt = |s: &Option<String>| s.clone().unwrap_or_else(|| "not installed".into());
        let mut s =
            format!("target:      {}\nhostname:    {}\nuser:        {}\n", self.target, self.hostname, self.user);
        s += &format!(
            "os:          {} ({} {})\narch:        {}\nkernel:      {}\n",
            self.os_name, self.os_id, self.os_version, self.arch, self.kernel
        );
        match &self.jetson {
            Some(j) => {
                s += &format!(
                    "jetson:      {}\nL4T:         {} (JetPack {})\n",
                    j.model,
                    j.l4t,
                    j.jetpack.as_deref().unwrap_or("unknown")
                );
                let modes: Vec<String> = j.power_modes.iter().map(|(i, n)| format!("{i}={n}")).collect();
                s += &format!(
                    "power mode:  {} (modes {})\n",
                    j.power_mode.as_ref().map(|m| format!("{} ({})", m.name, m.id)).unwrap_or("?".into()),
                    modes.join(", ")
                );
                s += &format!(
                    "QSPI fw:     {}\n",
                    j.qspi_firmware.as_ref().map(|q| q.raw.clone()).unwrap_or_else(|| "unknown".into())
                );
            }
            None => s += "jetson:      no (no /etc/nv_tegra_release)\n",
        }
        s += &format!("TensorRT:    {}\nCUDA:        {}\n", opt(&self.tensorrt), opt(&self.cuda));
        s += &format!(
            "disk free:   {}\nmemory:      {}\nswap:        {}\npackages:    {} installed\n",
            gib(self.disk_free_bytes),
            gib(self.mem_total_bytes),
            gib(self.swap_total_bytes),
            self.packages.len()
        );
        if self.realsense.is_empty() {
            s += "realsense:   none on USB\n";
        }
        for c in &self.realsense {
            s += &format!(
                "realsense:   {} serial {} on a {} link ({} Mb/s)\n",
                c.product,
                c.serial,
                if c.usb3() { "USB 3" } else { "USB 2" },
                c.speed_mbps
            );
        }
        s.trim_end().to_string()
    }
}

trait FilterOk {
    fn filter_ok(self) -> Result<super::CommandOutput>;
}

impl FilterOk for Result<super::CommandOutput> {
    fn filter_ok(self) -> Result<super::CommandOutput> {
        match self {
            Ok(o) if o.success() => Ok(o),
            Ok(o) => Err(crate::Error::runtime("command", o.tail(2))),
            Err(e) => Err(e),
        }
    }
}

/// A fixed script (no user data): one line per USB device with vendor, product, speed,
/// serial and product name.
const USB_SCRIPT: &str = r#"for d in /sys/bus/usb/devices/*; do [ -f "$d/idVendor" ] || continue; printf '%s\t%s\t%s\t%s\t%s\n' "$(cat "$d/idVendor")" "$(cat "$d/idProduct")" "$(cat "$d/speed" 2>/dev/null)" "$(cat "$d/serial" 2>/dev/null)" "$(cat "$d/product" 2>/dev/null)"; done"#;

/// Parses the USB listing of [`USB_SCRIPT`] into the RealSense cameras.
pub fn parse_usb(text: &str) -> Vec<UsbCamera> {
    text.lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            if f.len() < 5 || f[0] != INTEL_VENDOR {
                return None;
            }
            let (_, model) = REALSENSE_PRODUCTS.iter().find(|(p, _)| *p == f[1])?;
            Some(UsbCamera {
                product_id: f[1].to_string(),
                product: if f[4].is_empty() { format!("Intel RealSense {model}") } else { f[4].to_string() },
                serial: f[3].to_string(),
                speed_mbps: f[2].trim().parse::<f64>().map(|s| s as u32).unwrap_or(0),
            })
        })
        .collect()
}

/// `# R36 (release), REVISION: 4.3, GCID: ...` gives `36.4.3`.
pub fn parse_l4t(text: &str) -> Option<String> {
    let line = text.lines().find(|l| l.contains("(release)"))?;
    let major = line.split_whitespace().find_map(|w| w.strip_prefix('R'))?.trim_matches(|c: char| !c.is_ascii_digit());
    let rev = line.split("REVISION:").nth(1)?.split(',').next()?.trim();
    let mut parts: Vec<&str> = rev.split('.').collect();
    if parts.len() == 1 {
        parts.push("0");
    }
    Some(format!("{major}.{}", parts.join(".")))
}

/// The L4T branch whose firmware prints only `<revision>-<build>` (`5.0-35550185` = 35.5.0).
pub const R35_BRANCH: u32 = 35;

/// Parses `bios_version`: `BRANCH.MAJOR.MINOR[-gcid-BUILD]` (r36 and later, e.g.
/// `36.4.3-gcid-38968081`) or r35's `MAJOR.MINOR-BUILD` (`5.0-35550185` is 35.5.0); `None` for
/// anything else (empty, `Not Specified`, a PC's `F.20`, a bare `5.0` with no build).
pub fn parse_qspi_firmware(text: &str) -> Option<QspiFirmware> {
    let raw = text.trim_matches(|c: char| c.is_whitespace() || c == '\0');
    let (version, rest) = match raw.split_once(['-', ' ', '_']) {
        Some((v, r)) => (v, Some(r)),
        None => (raw, None),
    };
    let num = |p: &str| -> Option<u32> {
        (!p.is_empty() && p.len() <= 6 && p.bytes().all(|b| b.is_ascii_digit())).then(|| p.parse().ok())?
    };
    let parts: Vec<&str> = version.split('.').collect();
    let (major, minor, patch) = match parts[..] {
        [a, b, c] => (num(a)?, num(b)?, num(c)?),
        // r35: the revision, then the GCID build number (all digits).
        [b, c] => {
            let build = rest?;
            if build.is_empty() || !build.bytes().all(|d| d.is_ascii_digit()) {
                return None;
            }
            (R35_BRANCH, num(b)?, num(c)?)
        }
        _ => return None,
    };
    Some(QspiFirmware { raw: raw.to_string(), major, minor, patch })
}

/// Whether a Jetson's QSPI firmware boots an SD image of a JetPack major release.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case", tag = "verdict")]
pub enum QspiSupport {
    /// The firmware boots the image.
    Supported,
    /// The firmware is older than the image needs: it cannot boot it.
    TooOld { need: String, have: String },
    /// The firmware is newer than the image's release (a JetPack 5 image on 36.x firmware):
    /// NVIDIA's firmware is matched to its release, so the old image may not boot.
    Newer { have: String },
    /// The firmware version is not known.
    Unknown,
}

/// The QSPI firmware release (L4T major) a JetPack major release's SD image needs.
pub fn qspi_needed(image_jetpack_major: u32) -> u32 {
    match image_jetpack_major {
        0..=5 => 35,
        n => n + 30,
    }
}

/// Judges `firmware` for an SD image of JetPack `image_jetpack_major` (5 or 6): a JetPack 6
/// (L4T R36) image needs QSPI firmware 36.x or newer; JetPack 5 firmware (35.x, `5.0-35550185`)
/// boots JetPack 5 images and cannot boot JetPack 6 ones.
pub fn qspi_supports(image_jetpack_major: u32, firmware: Option<&QspiFirmware>) -> QspiSupport {
    let Some(fw) = firmware else { return QspiSupport::Unknown };
    let need = qspi_needed(image_jetpack_major);
    if fw.major < need {
        QspiSupport::TooOld { need: format!("{need}.x or newer"), have: fw.raw.clone() }
    } else if fw.major > need && image_jetpack_major <= 5 {
        QspiSupport::Newer { have: fw.raw.clone() }
    } else {
        QspiSupport::Supported
    }
}

/// What to do when the firmware cannot boot a JetPack 6 image, in NVIDIA's order: the updater
/// package is installed from a running JetPack 5.1.3 system (old firmware cannot boot a JetPack
/// 6 card, so it cannot come from one), and the JetPack 6 card is booted last
/// (NVIDIA-AI-IOT jetson-generative-ai-playground, docs/initial_setup_jon.md).
pub const QSPI_UPDATE_ADVICE: &str = "update the QSPI firmware to 36.x first. With a flashing host: put the \
     Jetson in recovery mode and run `pepper-kit flash l4t --bsp <JetPack 6 Linux_for_Tegra> --storage sd \
     --qspi-only`. Without one, NVIDIA's route: (1) boot the JetPack 5.1.3 SD image, let it update the firmware \
     and reboot (firmware 35.5.0, bios_version 5.0-35550185); (2) on that JetPack 5.1.3 system run \
     `sudo apt-get install nvidia-l4t-jetson-orin-nano-qspi-updater`; (3) reboot (the QSPI is updated to 36.x); \
     (4) power off, put in the JetPack 6 card and boot it, then reboot once more for the final update";

/// The JetPack release of an L4T release, exact or by its `major.minor` series.
pub fn jetpack_of(l4t: &str) -> Option<String> {
    if let Some((_, jp)) = JETPACK.iter().find(|(l, _)| *l == l4t) {
        return Some(jp.to_string());
    }
    let series = |v: &str| v.split('.').take(2).collect::<Vec<_>>().join(".");
    JETPACK.iter().rev().find(|(l, _)| series(l) == series(l4t)).map(|(_, jp)| format!("{jp} (series)"))
}

/// The power modes (`< POWER_MODEL ID=n NAME=... >`) and the default (`< PM_CONFIG DEFAULT=n >`).
pub fn parse_nvpmodel_conf(text: &str) -> (Vec<(u32, String)>, Option<u32>) {
    let attr = |line: &str, key: &str| -> Option<String> {
        line.split_whitespace()
            .find_map(|w| w.strip_prefix(&format!("{key}=")).map(|v| v.trim_end_matches('>').to_string()))
    };
    let mut modes = Vec::new();
    let mut default = None;
    for line in text.lines().map(str::trim) {
        if line.starts_with("< POWER_MODEL") {
            if let (Some(id), Some(name)) = (attr(line, "ID").and_then(|i| i.parse().ok()), attr(line, "NAME")) {
                modes.push((id, name));
            }
        } else if line.starts_with("< PM_CONFIG") {
            default = attr(line, "DEFAULT").and_then(|d| d.parse().ok());
        }
    }
    (modes, default)
}

/// `nvpmodel -q`: `NV Power Mode: 15W` then the id on the next line.
pub fn parse_nvpmodel_query(text: &str) -> Option<PowerMode> {
    let mut lines = text.lines().map(str::trim).skip_while(|l| !l.starts_with("NV Power Mode:"));
    let name = lines.next()?.strip_prefix("NV Power Mode:")?.trim().to_string();
    let id = lines.find_map(|l| l.parse().ok())?;
    Some(PowerMode { id, name })
}

fn parse_os_release(text: &str) -> BTreeMap<String, String> {
    text.lines()
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.trim().to_string(), v.trim().trim_matches('"').to_string()))
        .collect()
}

/// `dpkg-query -W -f '${Package}\t${db:Status-Abbrev}\t${Version}\n'`: the installed ones (`ii`).
pub fn parse_dpkg_list(text: &str) -> BTreeMap<String, String> {
    text.lines()
        .filter_map(|l| {
            let mut f = l.split('\t');
            let (name, status, version) = (f.next()?, f.next()?, f.next().unwrap_or(""));
            status
                .trim()
                .starts_with("ii")
                .then(|| (name.split(':').next().unwrap_or(name).to_string(), version.to_string()))
        })
        .collect()
}

fn meminfo(text: &str, key: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with(&format!("{key}:")))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_real_formats() {
        let rel = "# R36 (release), REVISION: 4.3, GCID: 38968081, BOARD: generic, EABI: aarch64, DATE: Wed Jan  8 01:49:37 UTC 2025\n";
        assert_eq!(parse_l4t(rel).as_deref(), Some("36.4.3"));
        assert_eq!(jetpack_of("36.4.3").as_deref(), Some("6.2"));
        assert_eq!(parse_l4t("# R35 (release), REVISION: 4.1, GCID: 1").as_deref(), Some("35.4.1"));
        let conf = "< POWER_MODEL ID=0 NAME=15W >\nCPU_ONLINE CORE_0 1\n< POWER_MODEL ID=1 NAME=25W >\n< PM_CONFIG DEFAULT=2 >\n";
        assert_eq!(parse_nvpmodel_conf(conf), (vec![(0, "15W".into()), (1, "25W".into())], Some(2)));
        assert_eq!(
            parse_nvpmodel_query("NV Power Mode: MAXN_SUPER\n2\n"),
            Some(PowerMode { id: 2, name: "MAXN_SUPER".into() })
        );
        let usb = "1d6b\t0003\t10000\t\txHCI Host Controller\n8086\t0b3a\t480\t123\tIntel(R) RealSense(TM) Depth Camera 435i\n";
        let cams = parse_usb(usb);
        assert_eq!(cams.len(), 1);
        assert!(!cams[0].usb3());
        let pk = parse_dpkg_list("curl\tii \t7.1\nold\trc \t1.0\nlibc6:arm64\tii \t2.35\n");
        assert_eq!(pk.keys().collect::<Vec<_>>(), ["curl", "libc6"]);
    }

    #[test]
    fn parses_qspi_firmware_versions_defensively() {
        let v = |s: &str| parse_qspi_firmware(s).map(|f| (f.major, f.minor, f.patch));
        assert_eq!(v("36.4.3-gcid-38968081\n"), Some((36, 4, 3)));
        assert_eq!(parse_qspi_firmware("36.4.3-gcid-38968081\n").unwrap().raw, "36.4.3-gcid-38968081");
        assert_eq!(v("36.3.0"), Some((36, 3, 0)));
        // JetPack 5.1.3's firmware (hardware-facts.md): the revision and the build of L4T 35.5.0.
        assert_eq!(v("5.0-35550185"), Some((35, 5, 0)));
        assert_eq!(parse_qspi_firmware("5.0-35550185\n").unwrap().version(), "35.5.0");
        // Another r35 revision, the same shape.
        assert_eq!(v("4.1-33958178"), Some((35, 4, 1)));
        assert_eq!(v("  36.4.4-gcid-41062509 \0"), Some((36, 4, 4)));
        for bad in [
            "",
            "\n",
            "Not Specified",
            "F.20",
            "36",
            "36.x.1",
            "1.2.3.4",
            "v36.4.3",
            "-36.4.3",
            "5.0",
            "5.0-",
            "5.0-abc",
        ] {
            assert_eq!(parse_qspi_firmware(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn jetpack_6_images_need_36_firmware() {
        let fw = |s: &str| parse_qspi_firmware(s).unwrap();
        assert_eq!(qspi_supports(6, Some(&fw("36.4.3-gcid-38968081"))), QspiSupport::Supported);
        assert_eq!(qspi_supports(6, Some(&fw("36.2.0-gcid-1"))), QspiSupport::Supported);
        assert_eq!(qspi_supports(6, Some(&fw("37.0.0-gcid-1"))), QspiSupport::Supported);
        for old in ["5.0-35550185", "4.1-33958178"] {
            assert_eq!(
                qspi_supports(6, Some(&fw(old))),
                QspiSupport::TooOld { need: "36.x or newer".into(), have: old.into() },
                "{old}"
            );
        }
        assert_eq!(qspi_supports(6, None), QspiSupport::Unknown);
        // A JetPack 5 image on JetPack 5 (35.x) firmware boots.
        assert_eq!(qspi_supports(5, Some(&fw("5.0-35550185"))), QspiSupport::Supported);
        assert_eq!(qspi_supports(5, Some(&fw("4.1-33958178"))), QspiSupport::Supported);
        assert_eq!(qspi_supports(5, Some(&fw("36.4.3-gcid-1"))), QspiSupport::Newer { have: "36.4.3-gcid-1".into() });
    }

    #[test]
    fn qspi_advice_follows_nvidias_order() {
        let a = QSPI_UPDATE_ADVICE;
        let at = |needle: &str| a.find(needle).unwrap_or_else(|| panic!("{needle:?} missing from {a}"));
        // Boot 5.1.3 and reboot, then install the updater there, reboot, and only then JetPack 6.
        let boot5 = at("boot the JetPack 5.1.3 SD image");
        let updater = at("sudo apt-get install nvidia-l4t-jetson-orin-nano-qspi-updater");
        let reboot = at("(3) reboot");
        let boot6 = at("put in the JetPack 6 card");
        assert!(boot5 < updater && updater < reboot && reboot < boot6, "{a}");
        assert!(a[boot5..updater].contains("reboot"), "the 5.1.3 card reboots before the updater: {a}");
        assert!(a[boot6..].contains("reboot once more"), "{a}");
        // The updater runs on the JetPack 5.1.3 system: no JetPack 6 card is named before it.
        assert!(!a[..updater].contains("JetPack 6 card") && !a[..updater].contains("JetPack 6.0 SD"), "{a}");
    }
}
