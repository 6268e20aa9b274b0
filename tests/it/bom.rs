//! `bom`: totals add up, formats agree, budget check, printed parts from the slicer.

use super::common::*;

fn bom_json(extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["--json", "bom"];
    args.extend_from_slice(extra);
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    json_lines(&o).remove(0)
}

#[test]
fn lines_and_totals_add_up() {
    let b = bom_json(&[]);
    let lines = b["lines"].as_array().unwrap();
    let mut sum = 0.0;
    for l in lines {
        let qty = l["qty"].as_f64().unwrap();
        let unit = l["unit_price_eur"].as_f64().unwrap();
        assert!((l["line_price_eur"].as_f64().unwrap() - qty * unit).abs() < 1e-9, "{l}");
        for k in ["supplier", "part_number", "category", "name"] {
            assert!(!l[k].as_str().unwrap().is_empty(), "{k} in {l}");
        }
        sum += qty * unit;
    }
    assert!((b["total_eur"].as_f64().unwrap() - sum).abs() < 1e-6);
    let cats: f64 = b["category_totals_eur"].as_object().unwrap().values().map(|v| v.as_f64().unwrap()).sum();
    assert!((cats - sum).abs() < 1e-6);
    assert_eq!(b["budget_eur"], 800.0);
    assert_eq!(b["within_budget"], sum <= 800.0);
    // Every printed part is in the BOM.
    for part in ["camera_mount", "box", "lid_jetson", "lid_battery"] {
        assert!(lines.iter().any(|l| l["category"] == "printed" && l["name"].as_str().unwrap().starts_with(part)));
    }
}

#[test]
fn the_budget_check_exits_1_when_over() {
    let total = bom_json(&[])["total_eur"].as_f64().unwrap();
    let under = format!("{}", (total - 1.0).floor());
    let over = format!("{}", (total + 1.0).ceil());
    assert_eq!(run(&["bom", "--check", "--budget", &under]).status.code(), Some(1));
    assert_eq!(run(&["bom", "--check", "--budget", &over]).status.code(), Some(0));
    assert_eq!(run(&["bom", "--budget", &under]).status.code(), Some(0), "no --check, no failure");
}

#[test]
fn csv_and_markdown_have_one_row_per_line() {
    let n = bom_json(&[])["lines"].as_array().unwrap().len();
    let csv = stdout(&run(&["bom", "--csv"]));
    assert_eq!(csv.lines().count(), n + 1);
    assert!(csv.lines().skip(1).all(|l| l.split(',').count() >= 9));
    let md = stdout(&run(&["bom", "--markdown"]));
    let rows = md.lines().take_while(|l| l.starts_with('|')).count();
    assert_eq!(rows, n + 2, "header, rule and one row per line");
}

#[test]
fn printed_parts_use_the_slicer_when_current_else_the_mesh_volume() {
    let sliced = bom_json(&[]);
    let empty = tempfile::tempdir().unwrap();
    let unsliced = bom_json(&["--stl-dir", empty.path().to_str().unwrap()]);
    let printed = |b: &serde_json::Value| -> Vec<serde_json::Value> {
        b["lines"].as_array().unwrap().iter().filter(|l| l["category"] == "printed").cloned().collect()
    };
    for (s, u) in printed(&sliced).iter().zip(printed(&unsliced)) {
        assert_eq!(s["filament_source"], "slicer", "cad/stl/print.json is current: {s}");
        assert!(s["print_time_s"].as_u64().unwrap() > 0);
        assert_eq!(u["filament_source"], "mesh_volume");
        assert_eq!(u["estimate"], true);
        // A part printed with partial infill weighs less than the solid part.
        assert!(s["mass_g"].as_f64().unwrap() < u["mass_g"].as_f64().unwrap(), "{s} vs {u}");
    }
}

#[test]
fn the_assembly_guide_holds_the_generated_bom_table() {
    let md = stdout(&run(&["bom", "--markdown"]));
    let guide = std::fs::read_to_string(root().join("docs/assembly.md")).unwrap();
    assert!(
        guide.contains(md.trim()),
        "docs/assembly.md's BOM table is out of date: regenerate it with `pepper-kit bom --markdown`"
    );
}

/// The printed parts' mass on a place, from the BOM's lines.
fn printed_mass(b: &serde_json::Value, place: &str) -> f64 {
    let lines = b["lines"].as_array().unwrap();
    lines
        .iter()
        .filter(|l| l["category"] == "printed" && l["location"] == place)
        .map(|l| l["mass_g"].as_f64().unwrap())
        .sum()
}

#[test]
fn the_mass_on_the_head_and_the_back_is_summed_per_place() {
    let b = bom_json(&[]);
    let m = &b["mass"];
    // By hand from bom/kit.toml. Head: camera 72 + 2 x M3x6 0.6 + 1/4-20 2.0 + VHB tape 2.0
    // = 77.2 g, plus the printed mount. Back: Jetson 176, battery 185, converter 60, SSD 8,
    // fuse 6, switch 5, XT60 10, DC cable 10, USB cable 30, Ethernet 20, 4 x M2.5 0.5, 4 x M2.5
    // insert 0.3, 8 x M3x8 0.8, 8 x M3 insert 0.5, strap 15,
    // cell alarm 10, 16 AWG wire 15, heat-shrink 3, battery's foam pad 4.5 = 571.1 g, plus the
    // box and lids. The charger,
    // its supply and the bag stay off the robot.
    assert!((m["head_g"].as_f64().unwrap() - printed_mass(&b, "head") - 77.2).abs() < 1e-6, "{m}");
    assert!((m["back_g"].as_f64().unwrap() - printed_mass(&b, "back") - 571.1).abs() < 1e-6, "{m}");
    assert!(printed_mass(&b, "head") > 5.0 && printed_mass(&b, "back") > 50.0, "the printed parts are counted");
    assert_eq!(m["head_limit_g"], 250.0);
    assert_eq!(m["within_limits"], true);
}

#[test]
fn the_check_fails_naming_the_place_over_its_mass_limit() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("kit.toml");
    std::fs::write(&path, pepper_kit::kit::DEFAULT_KIT_TOML.replace("head_g = 250.0", "head_g = 80.0")).unwrap();
    let o = run(&["bom", "--check", "--kit", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("Pepper's head") && e.contains("mass_limits.head_g"), "{e}");
    assert!(!e.contains("back"), "only the head is over: {e}");
    assert!(stdout(&o).contains("mass on the head") && stdout(&o).contains("OVER"));
}
