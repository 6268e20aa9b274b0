//! The kit description: defaults, overrides, rejection of bad files, `kit init`.

use super::common::*;
use pepper_kit::kit::{DEFAULT_KIT_TOML, Kit};

fn kit_with(from: &str, to: &str) -> String {
    assert!(DEFAULT_KIT_TOML.contains(from), "the default kit has {from:?}");
    DEFAULT_KIT_TOML.replacen(from, to, 1)
}

fn show_with(text: &str) -> std::process::Output {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("k.toml");
    std::fs::write(&f, text).unwrap();
    run(&["kit", "show", "--kit", f.to_str().unwrap()])
}

#[test]
fn the_built_in_kit_has_the_papers_figures_and_marks_estimates() {
    let kit = Kit::builtin();
    assert_eq!(kit.budget_eur, 800.0);
    assert_eq!(kit.required_runtime_min, 70.0);
    assert_eq!(kit.jetson.size_mm, [100.0, 79.0, 21.0]);
    // The Orin Nano carrier's 92 x 58 pattern, off-centre, from the DC-jack end of the I/O edge.
    assert_eq!(kit.jetson.holes_mm, [[4.0, 17.0], [96.0, 17.0], [4.0, 75.0], [96.0, 75.0]]);
    assert_eq!(kit.battery.cells, 3);
    assert!((kit.battery.nominal_v() - 11.1).abs() < 1e-9);
    // Prices are not in the hardware facts: every priced table is an estimate.
    for t in ["jetson", "camera", "battery", "dcdc", "printer"] {
        assert!(kit.estimated_tables().contains(&t), "{t} must be marked estimate");
    }
    assert!(kit.parts.iter().all(|p| p.estimate));
}

#[test]
fn an_unknown_key_is_refused_with_its_path() {
    let o = show_with(&kit_with("nozzle_mm = 0.4", "nozle_mm = 0.4"));
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("printer.nozle_mm") && e.contains("unknown field"), "{e}");
}

#[test]
fn impossible_values_are_refused_with_path_and_reason() {
    let o = show_with(&kit_with("wall_mm = 2.4", "wall_mm = -2.4"));
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("box.wall_mm = -2.4: must be a positive number"), "{}", stderr(&o));

    let o = show_with(&kit_with("usable_dod = 0.8", "usable_dod = 1.5"));
    assert!(stderr(&o).contains("battery.usable_dod"), "{}", stderr(&o));

    let o = show_with(&kit_with("configured_mode = \"7W\"", "configured_mode = \"20W\""));
    assert!(stderr(&o).contains("jetson.configured_mode"), "{}", stderr(&o));
}

#[test]
fn a_battery_too_big_for_the_bed_loads_as_data_and_fails_the_cad_check() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("k.toml");
    std::fs::write(&f, kit_with("size_mm = [106.0, 34.0, 25.0]", "size_mm = [106.0, 134.0, 25.0]")).unwrap();
    let kit = f.to_str().unwrap();
    assert!(run(&["kit", "show", "--kit", kit]).status.success());
    let out = dir.path().join("stl");
    let o = run(&["cad", "build", "--kit", kit, "--out", out.to_str().unwrap()]);
    let o = if o.status.success() { run(&["cad", "check", out.to_str().unwrap(), "--kit", kit]) } else { o };
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let text = format!("{}{}", stdout(&o), stderr(&o));
    assert!(text.contains("parts_fit_the_bed") && text.contains("too big for the"), "{text}");
}

#[test]
fn kit_init_writes_a_loadable_copy_and_does_not_overwrite() {
    let dir = tempfile::tempdir().unwrap();
    let o = run_in(dir.path(), &["kit", "init"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let written = dir.path().join("kit.toml");
    assert_eq!(Kit::load(Some(&written)).unwrap().0, Kit::builtin());

    std::fs::write(&written, kit_with("budget_eur = 800.0", "budget_eur = 650.0")).unwrap();
    let again = run_in(dir.path(), &["kit", "init"]);
    assert_eq!(again.status.code(), Some(2));
    assert!(stderr(&again).contains("--force"));
    // ./kit.toml is the kit in effect in its folder.
    let shown = json_lines(&run_in(dir.path(), &["--json", "kit", "show"]));
    assert_eq!(shown[0]["kit"]["budget_eur"], 650.0);
    assert!(shown[0]["source"].as_str().unwrap().contains("kit.toml"));

    let forced = run_in(dir.path(), &["kit", "init", "--force"]);
    assert!(forced.status.success());
    assert_eq!(std::fs::read_to_string(&written).unwrap(), DEFAULT_KIT_TOML);
}

#[test]
fn overrides_are_typed_and_checked() {
    let kit = Kit::builtin();
    let k = kit.with_overrides(&["printer.clearance_mm=0.5".into(), "box.vent_slot_count=4".into()]).unwrap();
    assert_eq!(k.printer.clearance_mm, 0.5);
    assert_eq!(k.box_.vent_slot_count, 4);
    assert!(kit.with_overrides(&["printer.nozle_mm=1".into()]).is_err());
    let e = kit.with_overrides(&["box.wall_mm=-1".into()]).unwrap_err().to_string();
    assert!(e.contains("box.wall_mm"), "{e}");
    assert!(kit.with_overrides(&["printer.clearance_mm=\"wide\"".into()]).is_err());
}
