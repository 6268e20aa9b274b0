//! What a built binary needs to start on a device, read from its ELF file: the architecture
//! (`e_machine`) and the glibc symbol versions it requires (`.gnu.version_r`, the "version
//! needs" the dynamic loader checks before running anything: a missing one is
//! `version 'GLIBC_2.34' not found`). Pure parsing of bytes, no I/O but [`read_requirements`];
//! [`check_runs_on`] judges a binary against a device's architecture and glibc.
//!
//! Formats from the System V gABI (ELF header, section headers) and the Linux Standard Base's
//! symbol versioning (`Elf_Verneed`, `Elf_Vernaux`: 16 bytes each, in ELF32 and ELF64 alike).

use std::path::Path;

use serde::Serialize;

use crate::error::{Error, Result};

/// `e_machine` of x86-64 (EM_X86_64).
const EM_X86_64: u16 = 62;
/// `e_machine` of 64-bit ARM (EM_AARCH64).
const EM_AARCH64: u16 = 183;
/// `sh_type` of the version needs (SHT_GNU_verneed).
const SHT_GNU_VERNEED: u32 = 0x6fff_fffe;
/// Size of `Elf_Verneed` and of `Elf_Vernaux`.
const VERNEED_SIZE: usize = 16;
/// More entries than any real binary has: a loop in corrupt `next` links stops here.
const MAX_ENTRIES: usize = 4096;

/// A binary's architecture, as `uname -m` names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Machine {
    X86_64,
    Aarch64,
    /// Any other `e_machine` value.
    Other(u16),
}

impl Machine {
    fn from_e_machine(value: u16) -> Self {
        match value {
            EM_X86_64 => Machine::X86_64,
            EM_AARCH64 => Machine::Aarch64,
            other => Machine::Other(other),
        }
    }

    /// Whether a device reporting `arch` (`uname -m`, or Debian's `dpkg --print-architecture`)
    /// runs this machine's code.
    pub fn matches(self, arch: &str) -> bool {
        match self {
            Machine::X86_64 => matches!(arch, "x86_64" | "amd64"),
            Machine::Aarch64 => matches!(arch, "aarch64" | "arm64"),
            Machine::Other(_) => false,
        }
    }
}

impl std::fmt::Display for Machine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Machine::X86_64 => f.write_str("x86_64"),
            Machine::Aarch64 => f.write_str("aarch64"),
            Machine::Other(v) => write!(f, "other (e_machine {v})"),
        }
    }
}

impl Serialize for Machine {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// One version a binary needs from a shared library (`libc.so.6` needs `GLIBC_2.17`, ...).
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct NeededVersion {
    pub library: String,
    pub version: String,
}

/// What a binary needs to start.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ElfInfo {
    /// What the messages call it: the file's path, or "the binary".
    pub name: String,
    pub machine: Machine,
    /// The newest `GLIBC_X.Y` it needs (None: no glibc version needed, e.g. a static binary).
    pub max_glibc: Option<(u32, u32)>,
    /// Every version it needs, in file order.
    pub needs: Vec<NeededVersion>,
}

/// Reads `bytes` as an ELF file: its architecture and the versions it needs. The error says
/// what is wrong with the file (not ELF, truncated, a table pointing outside it).
pub fn elf_requirements(bytes: &[u8]) -> std::result::Result<ElfInfo, String> {
    let elf = Reader::new(bytes)?;
    let machine = Machine::from_e_machine(elf.u16(18)?);
    let needs = elf.version_needs()?;
    let max_glibc = needs.iter().filter_map(|n| glibc_version(&n.version)).max();
    Ok(ElfInfo { name: "the binary".into(), machine, max_glibc, needs })
}

/// Reads the ELF file at `path` ([`elf_requirements`], named by its path).
pub fn read_requirements(path: &Path) -> Result<ElfInfo> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let mut info = elf_requirements(&bytes).map_err(|reason| {
        Error::input(path, format!("not a usable ELF binary: {reason}"))
            .with_hint("give the pepper-kit binary built for the device (tests/cross-build.sh)")
    })?;
    info.name = path.display().to_string();
    Ok(info)
}

/// `GLIBC_2.31` as (2, 31); `GLIBC_2.2.5` as (2, 2); anything else (GLIBC_PRIVATE, GLIBCXX_3.4,
/// GCC_3.0) None.
pub fn glibc_version(name: &str) -> Option<(u32, u32)> {
    let mut parts = name.strip_prefix("GLIBC_")?.split('.');
    let major = parts.next()?.parse().ok()?;
    let minor = parts.next()?.parse().ok()?;
    Some((major, minor))
}

/// Whether the binary described by `info` starts on a device of architecture `device_arch`
/// (`uname -m`) with glibc `device_glibc`; the error names the binary, what it needs, what the
/// device has, and the fix.
pub fn check_runs_on(info: &ElfInfo, device_arch: &str, device_glibc: (u32, u32)) -> std::result::Result<(), String> {
    if !info.machine.matches(device_arch) {
        return Err(format!(
            "{} is built for {}, but the device is {device_arch}: build the device's binary with \
             tests/cross-build.sh (target/aarch64-unknown-linux-gnu/release/pepper-kit) and give that one",
            info.name, info.machine
        ));
    }
    match info.max_glibc {
        Some(need) if need > device_glibc => Err(format!(
            "{} needs glibc {}.{} (GLIBC_{}.{}), but the device has glibc {}.{}{}: it would not start \
             (\"version 'GLIBC_{}.{}' not found\"); build it against glibc {}.{} or older with \
             tests/cross-build.sh (cargo zigbuild --target aarch64-unknown-linux-gnu.2.31)",
            info.name,
            need.0,
            need.1,
            need.0,
            need.1,
            device_glibc.0,
            device_glibc.1,
            release_of(device_glibc).map(|r| format!(" ({r})")).unwrap_or_default(),
            need.0,
            need.1,
            device_glibc.0,
            device_glibc.1,
        )),
        _ => Ok(()),
    }
}

/// The Jetson release a glibc version belongs to, for the messages.
fn release_of(glibc: (u32, u32)) -> Option<&'static str> {
    match glibc {
        (2, 31) => Some("Ubuntu 20.04, JetPack 5"),
        (2, 35) => Some("Ubuntu 22.04, JetPack 6"),
        _ => None,
    }
}

/// Bounds-checked reads of an ELF file of either class and byte order.
struct Reader<'a> {
    bytes: &'a [u8],
    wide: bool,
    little: bool,
}

impl<'a> Reader<'a> {
    fn new(bytes: &'a [u8]) -> std::result::Result<Self, String> {
        if bytes.len() < 16 || &bytes[..4] != b"\x7fELF" {
            return Err(format!("no ELF header (the file has {} bytes and does not start with \\x7fELF)", bytes.len()));
        }
        let wide = match bytes[4] {
            1 => false,
            2 => true,
            c => return Err(format!("unknown ELF class {c}")),
        };
        let little = match bytes[5] {
            1 => true,
            2 => false,
            d => return Err(format!("unknown ELF byte order {d}")),
        };
        let reader = Reader { bytes, wide, little };
        reader.slice(0, if wide { 64 } else { 52 }, "the ELF header")?;
        Ok(reader)
    }

    fn slice(&self, at: usize, len: usize, what: &str) -> std::result::Result<&'a [u8], String> {
        at.checked_add(len).and_then(|end| self.bytes.get(at..end)).ok_or_else(|| {
            format!(
                "truncated: {what} at byte {at} ({len} bytes) is past the end of the file ({} bytes)",
                self.bytes.len()
            )
        })
    }

    fn uint(&self, at: usize, len: usize) -> std::result::Result<u64, String> {
        let b = self.slice(at, len, "a field")?;
        let fold = |acc: u64, byte: &u8| (acc << 8) | u64::from(*byte);
        Ok(if self.little { b.iter().rev().fold(0, fold) } else { b.iter().fold(0, fold) })
    }

    fn u16(&self, at: usize) -> std::result::Result<u16, String> {
        self.uint(at, 2).map(|v| v as u16)
    }

    fn u32(&self, at: usize) -> std::result::Result<u32, String> {
        self.uint(at, 4).map(|v| v as u32)
    }

    /// An address-sized field (4 bytes in ELF32, 8 in ELF64), as an offset into the file.
    fn addr(&self, at: usize) -> std::result::Result<usize, String> {
        let v = self.uint(at, if self.wide { 8 } else { 4 })?;
        usize::try_from(v).map_err(|_| format!("offset {v} does not fit this machine"))
    }

    /// A NUL-terminated string at `at`.
    fn string(&self, at: usize) -> std::result::Result<String, String> {
        let tail = self.bytes.get(at..).ok_or_else(|| format!("truncated: a string at byte {at} is past the end"))?;
        let end = tail.iter().position(|&b| b == 0).ok_or_else(|| format!("the string at byte {at} has no end"))?;
        Ok(String::from_utf8_lossy(&tail[..end]).into_owned())
    }

    /// Section `index`'s (type, file offset, size, link).
    fn section(&self, index: usize) -> std::result::Result<(u32, usize, usize, usize), String> {
        let (shoff, shentsize) =
            if self.wide { (self.addr(0x28)?, self.u16(0x3a)?) } else { (self.addr(0x20)?, self.u16(0x2e)?) };
        let base = index
            .checked_mul(usize::from(shentsize))
            .and_then(|o| o.checked_add(shoff))
            .ok_or_else(|| "section table offset overflows".to_string())?;
        self.slice(base, usize::from(shentsize), &format!("section header {index}"))?;
        let (offset, size, link) = if self.wide { (0x18, 0x20, 0x28) } else { (0x10, 0x14, 0x18) };
        Ok((self.u32(base + 4)?, self.addr(base + offset)?, self.addr(base + size)?, self.u32(base + link)? as usize))
    }

    fn section_count(&self) -> std::result::Result<usize, String> {
        self.u16(if self.wide { 0x3c } else { 0x30 }).map(usize::from)
    }

    /// The entries of `.gnu.version_r`, following the `next` links (none: no section).
    fn version_needs(&self) -> std::result::Result<Vec<NeededVersion>, String> {
        let count = self.section_count()?;
        let mut needs = Vec::new();
        for index in 0..count {
            let (kind, offset, size, link) = self.section(index)?;
            if kind != SHT_GNU_VERNEED {
                continue;
            }
            self.slice(offset, size, ".gnu.version_r")?;
            let (_, strtab, strsize, _) = self.section(link)?;
            self.slice(strtab, strsize, "the version names' string table")?;
            let name = |at: u32| self.string(strtab + at as usize);
            let mut need = offset;
            for _ in 0..MAX_ENTRIES {
                self.slice(need, VERNEED_SIZE, "a version need")?;
                let library = name(self.u32(need + 4)?)?;
                let mut aux = need + self.u32(need + 8)? as usize;
                for _ in 0..self.u16(need + 2)? {
                    self.slice(aux, VERNEED_SIZE, "a needed version")?;
                    needs.push(NeededVersion { library: library.clone(), version: name(self.u32(aux + 8)?)? });
                    match self.u32(aux + 12)? {
                        0 => break,
                        next => aux += next as usize,
                    }
                }
                match self.u32(need + 12)? {
                    0 => break,
                    next => need += next as usize,
                }
            }
        }
        Ok(needs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The newest GLIBC_X.Y in `readelf -V FILE`'s version needs: binutils as the second way.
    fn readelf_max_glibc(path: &str) -> Option<(u32, u32)> {
        let out = std::process::Command::new("readelf").args(["-V", "--wide", path]).output().expect("readelf runs");
        assert!(out.status.success(), "readelf -V {path}: {}", String::from_utf8_lossy(&out.stderr));
        let text = String::from_utf8(out.stdout).unwrap();
        let needs = text.split("'.gnu.version_r'").nth(1).expect("readelf shows version needs");
        needs.split_whitespace().filter_map(glibc_version).max()
    }

    fn host_true() -> Vec<u8> {
        std::fs::read("/bin/true").expect("/bin/true")
    }

    #[test]
    fn this_machines_true_is_x86_64_and_needs_what_readelf_says() {
        let info = elf_requirements(&host_true()).unwrap();
        assert_eq!(info.machine, Machine::X86_64);
        assert_eq!(info.max_glibc, readelf_max_glibc("/bin/true"));
        assert!(info.max_glibc.is_some());
        assert!(info.needs.iter().all(|n| n.library == "libc.so.6"), "{:?}", info.needs);
        assert!(check_runs_on(&info, "x86_64", (2, 36)).is_ok());
    }

    #[test]
    fn glibc_names() {
        assert_eq!(glibc_version("GLIBC_2.31"), Some((2, 31)));
        assert_eq!(glibc_version("GLIBC_2.2.5"), Some((2, 2)));
        assert_eq!(glibc_version("GLIBC_PRIVATE"), None);
        assert_eq!(glibc_version("GLIBCXX_3.4.29"), None);
        assert_eq!(glibc_version("GCC_3.0"), None);
    }

    /// Mutations of a real binary: each changed field is seen.
    #[test]
    fn a_changed_machine_or_version_name_is_seen() {
        let original = host_true();
        let max = elf_requirements(&original).unwrap().max_glibc.unwrap();

        let mut arm = original.clone();
        arm[18..20].copy_from_slice(&EM_AARCH64.to_le_bytes());
        let info = elf_requirements(&arm).unwrap();
        assert_eq!(info.machine, Machine::Aarch64);
        let err = check_runs_on(&info, "x86_64", (2, 36)).unwrap_err();
        assert!(err.contains("built for aarch64") && err.contains("x86_64"), "{err}");

        // Rename the newest version the binary needs to a later one (same length).
        let old = format!("GLIBC_{}.{}\0", max.0, max.1);
        let new = format!("GLIBC_{}.{}\0", max.0, max.1 + 5);
        assert_eq!(old.len(), new.len(), "pick a minor that keeps the length");
        let at = original.windows(old.len()).position(|w| w == old.as_bytes()).expect("the name is in .dynstr");
        let mut later = original.clone();
        later[at..at + new.len()].copy_from_slice(new.as_bytes());
        assert_eq!(elf_requirements(&later).unwrap().max_glibc, Some((max.0, max.1 + 5)));
    }

    #[test]
    fn truncated_and_foreign_files_are_refused_with_a_reason() {
        let bytes = host_true();
        for len in [0, 3, 20, 63] {
            let err = elf_requirements(&bytes[..len]).unwrap_err();
            assert!(err.contains("ELF header") || err.contains("truncated"), "{len}: {err}");
        }
        // The headers are there but the section table (at the end of the file) is cut off.
        let err = elf_requirements(&bytes[..bytes.len() / 2]).unwrap_err();
        assert!(err.starts_with("truncated: section header"), "{err}");
        let err = elf_requirements(b"#!/bin/sh\necho hi\n").unwrap_err();
        assert!(err.contains("does not start with \\x7fELF"), "{err}");

        let dir = tempfile::tempdir().unwrap();
        let cut = dir.path().join("pepper-kit");
        std::fs::write(&cut, &bytes[..100]).unwrap();
        let e = read_requirements(&cut).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        assert!(e.to_string().contains("pepper-kit") && e.to_string().contains("truncated"), "{e}");
    }

    /// A binary needing 2.34 (what Debian 12's cross gcc gives) against both JetPacks.
    #[test]
    fn glibc_check_names_binary_need_device_and_fix() {
        let info = ElfInfo {
            name: "target/x/pepper-kit".into(),
            machine: Machine::Aarch64,
            max_glibc: Some((2, 34)),
            needs: vec![],
        };
        let err = check_runs_on(&info, "aarch64", (2, 31)).unwrap_err();
        for part in
            ["target/x/pepper-kit", "glibc 2.34", "glibc 2.31", "JetPack 5", "GLIBC_2.34' not found", "zigbuild"]
        {
            assert!(err.contains(part), "{part:?} missing in {err}");
        }
        assert!(check_runs_on(&info, "aarch64", (2, 35)).is_ok());
        assert!(check_runs_on(&info, "arm64", (2, 34)).is_ok());
        assert!(check_runs_on(&ElfInfo { max_glibc: None, ..info.clone() }, "aarch64", (2, 17)).is_ok());
        assert!(check_runs_on(&info, "armv7l", (2, 35)).is_err());
    }
}
