//! The architecture a binary is built for, from its ELF header (`e_machine`, offset 18), and
//! whether it matches a device's `uname -m`. A minimal read: the full check (GLIBC versions too)
//! is `elf.rs`'s.

use crate::error::{Error, Result};

/// The ELF machine of `bytes` (`EM_*` of the System V ABI: 62 x86-64, 183 AArch64, ...).
pub fn elf_machine(bytes: &[u8]) -> Option<u16> {
    if bytes.len() < 20 || &bytes[..4] != b"\x7fELF" {
        return None;
    }
    let m = [bytes[18], bytes[19]];
    // EI_DATA (offset 5): 1 little-endian, 2 big-endian.
    Some(if bytes[5] == 2 { u16::from_be_bytes(m) } else { u16::from_le_bytes(m) })
}

/// The `uname -m` name of an ELF machine.
pub fn machine_name(em: u16) -> String {
    match em {
        3 => "i686".into(),
        40 => "armv7l".into(),
        62 => "x86_64".into(),
        183 => "aarch64".into(),
        243 => "riscv64".into(),
        other => format!("ELF machine {other}"),
    }
}

/// Refuses a binary that is not an ELF executable for the device's `uname -m`.
pub fn check_binary_for(bytes: &[u8], binary: &str, device_arch: &str) -> Result<()> {
    let em = elf_machine(bytes).ok_or_else(|| {
        Error::input(binary, "not an ELF executable").with_hint("give the pepper-kit binary with --binary")
    })?;
    let device = if device_arch == "arm64" { "aarch64" } else { device_arch };
    if machine_name(em) != device {
        return Err(Error::input(binary, format!("built for {}, but the device is {device}", machine_name(em)))
            .with_hint("build for the Jetson (cargo build --release --target aarch64-unknown-linux-gnu) and pass it with --binary"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first 20 bytes of an ELF header with machine `em` (little-endian).
    fn header(em: u16) -> Vec<u8> {
        let mut h = b"\x7fELF\x02\x01\x01\0\0\0\0\0\0\0\0\0\x02\0".to_vec();
        h.extend_from_slice(&em.to_le_bytes());
        h
    }

    #[test]
    fn the_machine_is_read_at_offset_18() {
        assert_eq!(elf_machine(&header(183)), Some(183));
        // This test binary itself, read as deploy reads a binary.
        let me = std::fs::read(std::env::current_exe().unwrap()).unwrap();
        assert_eq!(machine_name(elf_machine(&me).unwrap()), std::env::consts::ARCH);
        assert_eq!(elf_machine(b"#!/bin/sh\necho not elf\n"), None);
    }

    #[test]
    fn an_x86_64_binary_is_refused_for_an_aarch64_device() {
        let e = check_binary_for(&header(62), "target/pepper-kit", "aarch64").unwrap_err();
        assert_eq!(e.to_string(), "target/pepper-kit: built for x86_64, but the device is aarch64");
        assert_eq!(e.exit_code(), 2);
        check_binary_for(&header(183), "b", "aarch64").unwrap();
        check_binary_for(&header(183), "b", "arm64").unwrap();
        // One byte changed: the machine no longer matches.
        let mut h = header(183);
        h[18] = 62;
        assert!(check_binary_for(&h, "b", "aarch64").is_err());
    }
}
