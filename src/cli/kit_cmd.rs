//! `pepper-kit kit show` / `kit init [FILE]`: the kit description in effect, and a copy of the
//! default one to edit.

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};

use super::Output;
use crate::error::{Error, Result};
use crate::kit::{DEFAULT_KIT_TOML, Kit, KitSource, LOCAL_KIT_FILE};

/// The `--kit` option of every command that reads the kit description.
#[derive(Debug, Args, Clone)]
pub struct KitArgs {
    /// Kit description (TOML) [default: ./kit.toml if present, else the built-in bom/kit.toml].
    #[arg(long, value_name = "FILE")]
    pub kit: Option<PathBuf>,
}

impl KitArgs {
    pub fn load(&self) -> Result<(Kit, KitSource)> {
        Kit::load(self.kit.as_deref())
    }
}

#[derive(Debug, Subcommand)]
pub enum KitCommand {
    /// Print the kit description in effect (TOML, or JSON with --json).
    Show(KitArgs),
    /// Write the default kit description to a file for editing.
    Init {
        /// Where to write it.
        #[arg(default_value = LOCAL_KIT_FILE)]
        file: PathBuf,
        /// Overwrite an existing file.
        #[arg(long)]
        force: bool,
    },
    /// The battery circuit: every wire, the safety checks, and a wiring diagram (--svg).
    Wiring {
        #[command(flatten)]
        kit: KitArgs,
        /// Draw the wiring diagram into this SVG file.
        #[arg(long, value_name = "FILE.svg")]
        svg: Option<PathBuf>,
        /// Exit 1 when a safety check fails.
        #[arg(long)]
        check: bool,
    },
}

pub fn run(cmd: KitCommand, out: &Output) -> Result<()> {
    match cmd {
        KitCommand::Show(args) => {
            let (kit, source) = args.load()?;
            out.record(&serde_json::json!({
                "source": source.to_string(),
                "estimated_tables": kit.estimated_tables(),
                "kit": kit,
            }));
            out.text(format!(
                "# kit: {source}\n# tables with estimates: {}\n{}",
                kit.estimated_tables().join(", "),
                kit.to_toml()
            ));
            Ok(())
        }
        KitCommand::Init { file, force } => init(&file, force, out),
        KitCommand::Wiring { kit, svg, check } => wiring(&kit, svg.as_deref(), check, out),
    }
}

fn init(file: &Path, force: bool, out: &Output) -> Result<()> {
    if file.exists() && !force {
        return Err(Error::usage(format!("{} exists; not overwriting it", file.display()))
            .with_hint("pass --force to replace it"));
    }
    std::fs::write(file, DEFAULT_KIT_TOML).map_err(|e| Error::io(file, e))?;
    out.record(&serde_json::json!({"written": file}));
    out.text(format!("wrote {}", file.display()));
    Ok(())
}

fn wiring(args: &KitArgs, svg: Option<&Path>, check: bool, out: &Output) -> Result<()> {
    let (kit, _) = args.load()?;
    let checks = crate::kit::power::checks(&kit);
    out.record(&serde_json::json!({"wires": kit.power.wires, "checks": checks}));
    let mut text = String::from("wires (source side -> load side):\n");
    for w in &kit.power.wires {
        let plug = w
            .connector
            .as_ref()
            .map(|c| format!(", {} ({} | {})", c.family, c.from_gender.as_str(), c.to_gender.as_str()));
        text += &format!(
            "  {:<16} -> {:<14} {} AWG {}, {:.0} mm{}\n",
            w.from,
            w.to,
            w.awg,
            w.colour,
            w.length_mm,
            plug.unwrap_or_default()
        );
    }
    text += "checks:\n";
    for c in &checks {
        text += &format!("  {:<4} {}: {}\n", if c.ok { "ok" } else { "FAIL" }, c.name, c.detail);
    }
    out.text(text.trim_end());
    if let Some(path) = svg {
        if path.extension().and_then(|e| e.to_str()) != Some("svg") {
            return Err(Error::usage(format!("--svg {}: the diagram is an SVG file", path.display()))
                .with_hint("name the file FILE.svg"));
        }
        super::output::write_text_atomic(path, &crate::bom::wiring::svg(&kit))?;
        out.record(&serde_json::json!({"event": "wiring_svg", "path": path}));
        out.text(format!("wiring diagram: {}", path.display()));
    }
    let failed = failed_power_checks(&kit);
    if check && !failed.is_empty() {
        return Err(Error::CheckFailed(failed.join("; ")));
    }
    Ok(())
}

/// The battery circuit's failed safety checks, as sentences (also judged by `bom --check`).
pub fn failed_power_checks(kit: &crate::kit::Kit) -> Vec<String> {
    crate::kit::power::checks(kit)
        .into_iter()
        .filter(|c| !c.ok)
        .map(|c| format!("battery circuit: {}: {}", c.name, c.detail))
        .collect()
}
