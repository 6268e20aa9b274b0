//! Slicing with PrusaSlicer's command line (`prusa-slicer --export-gcode`): the kit's printer
//! settings in, filament use and print time out (parsed from the G-code's closing comments).
//! The results of `cad build --slice` are kept beside the STL files in `print.json`, keyed by
//! a fingerprint of each STL, so the BOM can use them without slicing again.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::kit::Kit;

/// The slicer program.
pub const PRUSA_SLICER: &str = "prusa-slicer";

/// The file beside the STL files that keeps the slicer's results.
pub const PRINT_FILE: &str = "print.json";

/// What the slicer says about one part.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SliceResult {
    /// Fingerprint of the STL that was sliced ([`fingerprint`]).
    pub stl_fingerprint: String,
    pub filament_mm: f64,
    pub filament_cm3: f64,
    pub filament_g: f64,
    pub print_time_s: u64,
    pub slicer: String,
}

/// `print.json`: slicer results per part.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrintFile {
    pub parts: BTreeMap<String, SliceResult>,
}

impl PrintFile {
    /// Reads `dir/print.json`, empty when there is none.
    pub fn load(dir: &Path) -> Result<PrintFile> {
        let path = dir.join(PRINT_FILE);
        if !path.is_file() {
            return Ok(PrintFile::default());
        }
        let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
        serde_json::from_str(&text).map_err(|e| Error::input(&path, format!("not a print file: {e}")))
    }

    pub fn save(&self, dir: &Path) -> Result<()> {
        let path = dir.join(PRINT_FILE);
        let text = serde_json::to_string_pretty(self).expect("serialises") + "\n";
        std::fs::write(&path, text).map_err(|e| Error::io(&path, e))
    }

    /// The result for `part` if it was sliced from exactly these STL bytes.
    pub fn current(&self, part: &str, stl: &[u8]) -> Option<&SliceResult> {
        self.parts.get(part).filter(|r| r.stl_fingerprint == fingerprint(stl))
    }
}

/// FNV-1a 64 of the bytes, as hex.
pub fn fingerprint(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// Whether the slicer can be run.
pub fn available() -> bool {
    Command::new(PRUSA_SLICER).arg("--help").output().map(|o| o.status.success()).unwrap_or(false)
}

/// The kit's printer settings as PrusaSlicer configuration keys and values: given as
/// command-line options to [`slice`], and written into the 3MF files ([`super::threemf`]).
pub fn settings(kit: &Kit) -> Vec<(&'static str, String)> {
    let p = &kit.printer;
    vec![
        ("nozzle_diameter", p.nozzle_mm.to_string()),
        ("layer_height", p.layer_height_mm.to_string()),
        ("first_layer_height", p.layer_height_mm.to_string()),
        ("perimeters", p.perimeters.to_string()),
        ("fill_density", format!("{}%", p.infill_percent)),
        ("filament_type", p.filament.clone()),
        ("filament_diameter", p.filament_diameter_mm.to_string()),
        ("filament_density", p.filament_density_g_cm3.to_string()),
        ("filament_cost", p.filament_price_eur_per_kg.to_string()),
        ("brim_width", p.brim_mm.to_string()),
        ("bed_shape", format!("0x0,{}x0,{}x{},0x{}", p.bed_mm[0], p.bed_mm[0], p.bed_mm[1], p.bed_mm[1])),
        ("max_print_height", p.bed_mm[2].to_string()),
    ]
}

/// Slices `stl` with the kit's printer settings.
pub fn slice(kit: &Kit, stl: &Path) -> Result<SliceResult> {
    let p = &kit.printer;
    let dir = super::ScratchDir::new("slice")?;
    let gcode = dir.path().join("part.gcode");
    let mut command = Command::new(PRUSA_SLICER);
    command.arg("--export-gcode");
    for (key, value) in settings(kit) {
        command.arg(format!("--{}", key.replace('_', "-"))).arg(value);
    }
    let output = command
        .args(["--center", &format!("{},{}", p.bed_mm[0] / 2.0, p.bed_mm[1] / 2.0)])
        .arg("--output")
        .arg(&gcode)
        .arg(stl)
        .output()
        .map_err(|e| {
            Error::runtime(PRUSA_SLICER, e.to_string()).with_hint("install it: apt-get install prusa-slicer")
        })?;
    let text = std::fs::read_to_string(&gcode).unwrap_or_default();
    if !output.status.success() || text.is_empty() {
        let err = String::from_utf8_lossy(&output.stderr);
        let last: Vec<&str> = err.lines().filter(|l| !l.contains("[trace]")).collect();
        return Err(Error::runtime(
            format!("{PRUSA_SLICER} {}", stl.display()),
            format!("slicing failed ({}): {}", output.status, last.join(" | ")),
        ));
    }
    let stl_bytes = std::fs::read(stl).map_err(|e| Error::io(stl, e))?;
    parse_gcode_summary(&text, &fingerprint(&stl_bytes))
        .ok_or_else(|| Error::runtime(PRUSA_SLICER, "no filament/time summary in the G-code"))
}

/// Reads the `; filament used [...] = ...` and `; estimated printing time (normal mode) = ...`
/// comments PrusaSlicer writes at the end of its G-code.
pub fn parse_gcode_summary(gcode: &str, stl_fingerprint: &str) -> Option<SliceResult> {
    let value = |key: &str| {
        gcode.lines().rev().find_map(|l| {
            l.strip_prefix("; ")
                .and_then(|r| r.strip_prefix(key))
                .and_then(|r| r.trim_start().strip_prefix('='))
                .map(|v| v.trim().to_string())
        })
    };
    let num = |key: &str| value(key).and_then(|v| v.parse::<f64>().ok());
    let slicer = gcode
        .lines()
        .next()
        .and_then(|l| l.strip_prefix("; generated by "))
        .map(|s| s.split(" on ").next().unwrap_or(s).to_string())
        .unwrap_or_else(|| PRUSA_SLICER.to_string());
    Some(SliceResult {
        stl_fingerprint: stl_fingerprint.to_string(),
        filament_mm: num("filament used [mm]")?,
        filament_cm3: num("filament used [cm3]")?,
        filament_g: num("filament used [g]")?,
        print_time_s: parse_duration(&value("estimated printing time (normal mode)")?)?,
        slicer,
    })
}

/// `1d 2h 3m 4s` (any subset) in seconds.
pub fn parse_duration(text: &str) -> Option<u64> {
    let mut total = 0;
    let mut any = false;
    for part in text.split_whitespace() {
        let (n, unit) = part.split_at(part.find(|c: char| !c.is_ascii_digit())?);
        let n: u64 = n.parse().ok()?;
        total += n * match unit {
            "d" => 86_400,
            "h" => 3_600,
            "m" => 60,
            "s" => 1,
            _ => return None,
        };
        any = true;
    }
    any.then_some(total)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_parse() {
        assert_eq!(parse_duration("22m 14s"), Some(22 * 60 + 14));
        assert_eq!(parse_duration("1d 2h 0m 5s"), Some(86_400 + 7_200 + 5));
        assert_eq!(parse_duration("soon"), None);
    }

    #[test]
    fn the_summary_comments_are_read() {
        let g = "; generated by PrusaSlicer 2.5.0+UNKNOWN on 2026-12-12 at 22:10:22 UTC\nG1 X1\n; filament used [mm] = 1871.11\n; filament used [cm3] = 4.50\n; filament used [g] = 5.72\n; estimated printing time (normal mode) = 22m 14s\n";
        let r = parse_gcode_summary(g, "ab").unwrap();
        assert_eq!(r.filament_g, 5.72);
        assert_eq!(r.print_time_s, 1334);
        assert_eq!(r.slicer, "PrusaSlicer 2.5.0+UNKNOWN");
        assert!(parse_gcode_summary("G1 X1\n", "ab").is_none());
    }
}
