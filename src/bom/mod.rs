//! The bill of materials: the kit's bought components and parts plus the printed parts, with
//! quantity, unit and line price, supplier, part number and category; totals per category and
//! the grand total against the budget. Printed parts are costed from the slicer's filament
//! use when `print.json` beside the STL files matches the current geometry, else from the
//! mesh volume at the filament's density (a solid part: an upper bound), and say which.
//! The masses are summed per place on the robot (head, back) against the kit's limits.

pub mod wiring;

use std::collections::BTreeMap;

use serde::Serialize;

use crate::cad::BuiltPart;
use crate::cad::slicer::PrintFile;
use crate::kit::{Kit, Location};

/// One line of the BOM.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BomLine {
    pub category: String,
    pub name: String,
    pub qty: u32,
    pub unit_price_eur: f64,
    pub line_price_eur: f64,
    pub supplier: String,
    pub part_number: String,
    /// Mass of the line (all units).
    pub mass_g: f64,
    /// Whether the price or mass is an estimate.
    pub estimate: bool,
    pub location: Location,
    /// Where a printed part's filament figure comes from: `slicer` or `mesh_volume`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub filament_source: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub print_time_s: Option<u64>,
}

/// The whole BOM.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Bom {
    pub lines: Vec<BomLine>,
    pub category_totals_eur: BTreeMap<String, f64>,
    pub total_eur: f64,
    pub budget_eur: f64,
    pub within_budget: bool,
    pub total_mass_g: f64,
    pub mass: MassBudget,
}

/// The mass carried on the head and on the back, against the kit's limits.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MassBudget {
    pub head_g: f64,
    pub head_limit_g: f64,
    pub back_g: f64,
    pub back_limit_g: f64,
    pub within_limits: bool,
}

impl MassBudget {
    /// The places over their limit, as sentences.
    pub fn over(&self) -> Vec<String> {
        [("head", self.head_g, self.head_limit_g), ("back", self.back_g, self.back_limit_g)]
            .into_iter()
            .filter(|(_, m, limit)| m > limit)
            .map(|(place, m, limit)| {
                format!("the parts on Pepper's {place} weigh {m:.0} g, over the {limit:.0} g of mass_limits.{place}_g")
            })
            .collect()
    }
}

/// The category of printed parts.
pub const PRINTED: &str = "printed";

/// Builds the BOM from the kit, the generated parts and the slicer results.
pub fn bom(kit: &Kit, parts: &[BuiltPart], print: &PrintFile, budget_eur: f64) -> Bom {
    let mut lines = Vec::new();
    let mut item = |category: &str, name: &str, price: f64, supplier: &str, pn: &str, mass: f64, est: bool, at| {
        lines.push(BomLine {
            category: category.to_string(),
            name: name.to_string(),
            qty: 1,
            unit_price_eur: price,
            line_price_eur: price,
            supplier: supplier.to_string(),
            part_number: pn.to_string(),
            mass_g: mass,
            estimate: est,
            location: at,
            filament_source: None,
            print_time_s: None,
        })
    };
    let j = &kit.jetson;
    item("electronics", &j.name, j.price_eur, &j.supplier, &j.part_number, j.mass_g, j.estimate, Location::Back);
    let c = &kit.camera;
    item("electronics", &c.name, c.price_eur, &c.supplier, &c.part_number, c.mass_g, c.estimate, Location::Head);
    let b = &kit.battery;
    item("power", &b.name, b.price_eur, &b.supplier, &b.part_number, b.mass_g, b.estimate, Location::Back);
    let d = &kit.dcdc;
    item("power", &d.name, d.price_eur, &d.supplier, &d.part_number, d.mass_g, d.estimate, Location::Back);
    for p in &kit.parts {
        lines.push(BomLine {
            category: p.category.clone(),
            name: p.name.clone(),
            qty: p.qty,
            unit_price_eur: p.unit_price_eur,
            line_price_eur: p.unit_price_eur * f64::from(p.qty),
            supplier: p.supplier.clone(),
            part_number: p.part_number.clone(),
            mass_g: p.mass_g * f64::from(p.qty),
            estimate: p.estimate,
            location: p.location,
            filament_source: None,
            print_time_s: None,
        });
    }
    let pr = &kit.printer;
    for part in parts {
        let name = part.name.as_str();
        let (grams, source, time) = match print.current(name, &part.stl) {
            Some(r) => (r.filament_g, "slicer", Some(r.print_time_s)),
            None => (part.mesh.volume() / 1000.0 * pr.filament_density_g_cm3, "mesh_volume", None),
        };
        let price = grams / 1000.0 * pr.filament_price_eur_per_kg;
        lines.push(BomLine {
            category: PRINTED.to_string(),
            name: format!("{name} ({:.0} g {})", grams, pr.filament),
            qty: 1,
            unit_price_eur: price,
            line_price_eur: price,
            supplier: "printed (pepper-kit cad build)".to_string(),
            part_number: format!("cad/stl/{name}.stl"),
            mass_g: grams,
            estimate: source != "slicer",
            location: part.name.location(),
            filament_source: Some(source.to_string()),
            print_time_s: time,
        });
    }
    let mut category_totals_eur = BTreeMap::new();
    for l in &lines {
        *category_totals_eur.entry(l.category.clone()).or_insert(0.0) += l.line_price_eur;
    }
    let total_eur: f64 = lines.iter().map(|l| l.line_price_eur).sum();
    let total_mass_g = lines.iter().map(|l| l.mass_g).sum();
    let at = |place| lines.iter().filter(|l| l.location == place).map(|l| l.mass_g).sum::<f64>();
    let limits = &kit.mass_limits;
    let (head_g, back_g) = (at(Location::Head), at(Location::Back));
    let mass = MassBudget {
        head_g,
        head_limit_g: limits.head_g,
        back_g,
        back_limit_g: limits.back_g,
        within_limits: head_g <= limits.head_g && back_g <= limits.back_g,
    };
    Bom {
        lines,
        category_totals_eur,
        total_eur,
        budget_eur,
        within_budget: total_eur <= budget_eur,
        total_mass_g,
        mass,
    }
}

impl MassBudget {
    /// Two lines: the head and the back against their limits.
    pub fn to_text(&self) -> String {
        let line = |place: &str, m: f64, limit: f64| {
            format!("mass on the {place:<5} {m:>6.0} g of {limit:.0} g: {}", if m <= limit { "ok" } else { "OVER" })
        };
        format!("{}\n{}", line("head", self.head_g, self.head_limit_g), line("back", self.back_g, self.back_limit_g))
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_string() }
}

impl Bom {
    /// CSV with a header; one row per line.
    pub fn to_csv(&self) -> String {
        let mut out =
            String::from("category,name,qty,unit_price_eur,line_price_eur,supplier,part_number,mass_g,estimate\n");
        for l in &self.lines {
            out.push_str(&format!(
                "{},{},{},{:.2},{:.2},{},{},{:.1},{}\n",
                csv_field(&l.category),
                csv_field(&l.name),
                l.qty,
                l.unit_price_eur,
                l.line_price_eur,
                csv_field(&l.supplier),
                csv_field(&l.part_number),
                l.mass_g,
                l.estimate
            ));
        }
        out
    }

    /// A Markdown table, then the totals.
    pub fn to_markdown(&self) -> String {
        let esc = |s: &str| s.replace('|', "\\|");
        let mut out = String::from(
            "| category | item | qty | unit EUR | line EUR | supplier | part number |\n|---|---|---:|---:|---:|---|---|\n",
        );
        for l in &self.lines {
            out.push_str(&format!(
                "| {} | {}{} | {} | {:.2} | {:.2} | {} | {} |\n",
                esc(&l.category),
                esc(&l.name),
                if l.estimate { " (est.)" } else { "" },
                l.qty,
                l.unit_price_eur,
                l.line_price_eur,
                esc(&l.supplier),
                esc(&l.part_number)
            ));
        }
        out.push_str("\n| category | total EUR |\n|---|---:|\n");
        for (c, t) in &self.category_totals_eur {
            out.push_str(&format!("| {} | {:.2} |\n", esc(c), t));
        }
        out.push_str(&format!("| **total** | **{:.2}** |\n| budget | {:.2} |\n", self.total_eur, self.budget_eur));
        out
    }

    /// A plain-text table for the terminal.
    pub fn to_table(&self) -> String {
        let mut out = format!(
            "{:<12} {:<56} {:>3} {:>9} {:>9}  {}\n",
            "category", "item", "qty", "unit EUR", "line EUR", "supplier / part number"
        );
        for l in &self.lines {
            let mut name = l.name.clone();
            if l.estimate {
                name.push_str(" *");
            }
            out.push_str(&format!(
                "{:<12} {:<56} {:>3} {:>9.2} {:>9.2}  {} / {}\n",
                l.category, name, l.qty, l.unit_price_eur, l.line_price_eur, l.supplier, l.part_number
            ));
        }
        out.push('\n');
        for (c, t) in &self.category_totals_eur {
            out.push_str(&format!("{c:<12} {t:>9.2} EUR\n"));
        }
        out.push_str(&format!(
            "{:<12} {:>9.2} EUR of {:.2} EUR budget: {}\n(* estimate; total mass {:.0} g)\n\n{}",
            "total",
            self.total_eur,
            self.budget_eur,
            if self.within_budget { "within budget" } else { "OVER BUDGET" },
            self.total_mass_g,
            self.mass.to_text()
        ));
        out
    }
}
