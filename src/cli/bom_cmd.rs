//! `pepper-kit bom`: the bill of materials as a table, CSV, Markdown or JSON, and a budget check.

use std::path::PathBuf;

use clap::Args;

use super::Output;
use super::kit_cmd::KitArgs;
use crate::cad::{self, slicer::PrintFile};
use crate::error::{Error, Result};

#[derive(Debug, Args)]
pub struct BomArgs {
    #[command(flatten)]
    pub kit: KitArgs,
    /// Exit 1 when the total is over the budget, a place on the robot over its mass limit, or a safety check of the battery circuit fails.
    #[arg(long)]
    pub check: bool,
    /// Budget in EUR [default: the kit's budget_eur, 800].
    #[arg(long, value_name = "EUR")]
    pub budget: Option<f64>,
    /// CSV output.
    #[arg(long, conflicts_with = "markdown")]
    pub csv: bool,
    /// Markdown table output (for the docs).
    #[arg(long)]
    pub markdown: bool,
    /// Folder with the slicer results (print.json) of the printed parts.
    #[arg(long, value_name = "DIR", default_value = cad::STL_DIR)]
    pub stl_dir: PathBuf,
}

pub fn run(args: BomArgs, out: &Output) -> Result<()> {
    let (kit, _) = args.kit.load()?;
    let budget = args.budget.unwrap_or(kit.budget_eur);
    if !(budget.is_finite() && budget >= 0.0) {
        return Err(Error::usage(format!("--budget {budget}: must be a non-negative number")));
    }
    let parts = cad::build_all(&kit);
    let print = PrintFile::load(&args.stl_dir)?;
    let bom = crate::bom::bom(&kit, &parts, &print, budget);
    out.record(&bom);
    if args.csv {
        out.text(bom.to_csv().trim_end());
    } else if args.markdown {
        out.text(bom.to_markdown().trim_end());
    } else {
        out.text(bom.to_table());
    }
    if args.check {
        let mut failures = bom.mass.over();
        failures.extend(super::kit_cmd::failed_power_checks(&kit));
        if !bom.within_budget {
            failures.insert(0, format!("the kit costs {:.2} EUR, over the {:.2} EUR budget", bom.total_eur, budget));
        }
        if !failures.is_empty() {
            return Err(Error::CheckFailed(failures.join("; ")));
        }
    }
    Ok(())
}
