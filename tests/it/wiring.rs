//! The battery circuit: the shipped kit passes every safety check, each plausible wiring or
//! sizing mistake is caught by exactly the check it belongs to (mutations of the kit file), and
//! the wiring diagram is well-formed SVG that shows the wires and the verdicts.

use super::common::*;
use pepper_kit::kit::{DEFAULT_KIT_TOML, Kit};

const XT60: &str = r#"connector = { family = "XT60", from_gender = "female", to_gender = "male" }"#;

fn kit_file(dir: &tempfile::TempDir, text: &str) -> String {
    let f = dir.path().join("kit.toml");
    std::fs::write(&f, text).unwrap();
    f.to_str().unwrap().to_string()
}

/// The names of the failing checks of `text`, from `kit wiring --check --json`, and its exit code.
fn failing(text: &str) -> (Option<i32>, Vec<String>, String) {
    let dir = tempfile::tempdir().unwrap();
    let o = run(&["kit", "wiring", "--check", "--json", "--kit", &kit_file(&dir, text)]);
    let first = stdout(&o).lines().next().unwrap_or("{}").to_string();
    let v: serde_json::Value = serde_json::from_str(&first).unwrap_or_default();
    let names = v["checks"]
        .as_array()
        .map(|a| a.iter().filter(|c| c["ok"] == false).map(|c| c["name"].as_str().unwrap().to_string()).collect())
        .unwrap_or_default();
    (o.status.code(), names, stderr(&o) + &stdout(&o))
}

fn mutated(from: &str, to: &str) -> String {
    assert!(DEFAULT_KIT_TOML.contains(from), "the default kit has {from:?}");
    DEFAULT_KIT_TOML.replacen(from, to, 1)
}

#[test]
fn the_shipped_circuit_passes_every_check() {
    let (code, failed, text) = failing(DEFAULT_KIT_TOML);
    assert_eq!(code, Some(0), "{text}");
    assert!(failed.is_empty(), "{failed:?}");
    // bom --check judges the circuit too, and passes on the shipped kit.
    let o = run(&["bom", "--check"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

#[test]
fn each_mistake_is_caught_by_its_own_check() {
    let wire = |from: &str, to: &str| {
        format!("\n[[power.wires]]\nfrom = \"{from}\"\nto = \"{to}\"\nawg = 16\ncolour = \"red\"\nlength_mm = 50.0\n")
    };
    let cases: Vec<(&str, String, &[&str])> = vec![
        // The pigtail bought with the pack's gender: the halves do not mate.
        (
            "XT60 pigtail of the wrong gender",
            mutated(XT60, r#"connector = { family = "XT60", from_gender = "female", to_gender = "female" }"#),
            &["connectors"],
        ),
        (
            "XT60 genders swapped (the pack's contacts exposed)",
            mutated(XT60, r#"connector = { family = "XT60", from_gender = "male", to_gender = "female" }"#),
            &["connectors"],
        ),
        // 3 A x 75 % = 2.25 A, under the 3.40 A peak.
        ("fuse too small", mutated("fuse_a = 5.0", "fuse_a = 3.0"), &["fuse carries the load"]),
        // A 30 A fuse no longer protects 16 AWG (22 A) wire, and the 10 A switch.
        ("fuse too big", mutated("fuse_a = 5.0", "fuse_a = 30.0"), &["wire gauge", "switch rating"]),
        // A wire from the pack's + straight to the switch: the fuse no longer interrupts the feed.
        (
            "fuse bypassed",
            format!("{}\n{}", DEFAULT_KIT_TOML.trim_end(), wire("battery:+", "switch:a")),
            &["fuse in the feed"],
        ),
        (
            "switch inside the closed box",
            mutated("switch_place = \"outside_wall\"", "switch_place = \"inside\""),
            &["switch reachable"],
        ),
        (
            "no cutoff before the cells' minimum",
            mutated("cutoff_cell_v = 3.4", "cutoff_cell_v = 3.0"),
            &["low-voltage cutoff", "fuse carries the load"],
        ),
        ("alarm after the cutoff", mutated("alarm_cell_v = 3.5", "alarm_cell_v = 3.3"), &["low-voltage alarm"]),
        // Converter input leads swapped: reverse polarity into the converter.
        (
            "converter input reversed",
            mutated("to = \"dcdc:in+\"", "to = \"dcdc:in-\"").replacen(
                "from = \"battery:-\"\nto = \"dcdc:in-\"",
                "from = \"battery:-\"\nto = \"dcdc:in+\"",
                1,
            ),
            &["polarity", "fuse in the feed", "switch in the feed"],
        ),
        ("converter set above the jack's range", mutated("output_v = 19.0", "output_v = 24.0"), &["input range"]),
        // The pack on the jack while the converter is still wired: nothing reaches the jack from the pack.
        (
            "direct feed without rewiring",
            mutated("direct_feed = false", "direct_feed = true"),
            &["polarity", "fuse in the feed", "switch in the feed"],
        ),
        // A thin wire on the fused side: 22 AWG carries 7 A, over the 5 A fuse, but 24 AWG only 3.5 A.
        ("wire too thin", mutated("awg = 16", "awg = 24"), &["wire gauge"]),
    ];
    for (what, text, expected) in cases {
        let (code, failed, out) = failing(&text);
        assert_eq!(code, Some(1), "{what}: {out}");
        let mut expected: Vec<String> = expected.iter().map(|s| s.to_string()).collect();
        expected.sort();
        let mut failed = failed;
        failed.sort();
        assert_eq!(failed, expected, "{what}: {out}");
        // bom --check fails on it too, naming the check.
        let dir = tempfile::tempdir().unwrap();
        let o = run(&["bom", "--check", "--kit", &kit_file(&dir, &text)]);
        assert_eq!(o.status.code(), Some(1), "{what}: {}", stderr(&o));
        assert!(stderr(&o).contains(&format!("battery circuit: {}", expected[0])), "{what}: {}", stderr(&o));
    }
}

#[test]
fn the_pack_may_feed_the_jack_directly_only_when_rewired_and_within_its_range() {
    // Rewired: the converter's leads go to the jack, the converter is gone from the circuit.
    let direct = mutated("direct_feed = false", "direct_feed = true")
        .replacen("to = \"dcdc:in+\"", "to = \"jetson:dc+\"", 1)
        .replacen("from = \"battery:-\"\nto = \"dcdc:in-\"", "from = \"battery:-\"\nto = \"jetson:dc-\"", 1);
    let out_wire = |pole: &str, colour: &str| {
        format!(
            "[[power.wires]]\nfrom = \"dcdc:out{pole}\"\nto = \"jetson:dc{pole}\"\nawg = 18\ncolour = \"{colour}\"\nlength_mm = 300.0\nconnector = {{ family = \"DC barrel 5.5x2.5\", from_gender = \"male\", to_gender = \"female\" }}\n\n"
        )
    };
    let strip = |t: &str| {
        let (plus, minus) = (out_wire("+", "red"), out_wire("-", "black"));
        assert!(t.contains(&plus) && t.contains(&minus), "the converter's output wires are in the kit");
        t.replacen(&plus, "", 1).replacen(&minus, "", 1)
    };
    let direct = strip(&direct);
    let (code, failed, out) = failing(&direct);
    // 3 x 3.4 = 10.2 V to 12.6 V, inside the second-hand 9-20 V: it passes the checks.
    assert_eq!((code, failed.clone()), (Some(0), vec![]), "{out}");
    // With a cutoff that lets the pack sag below the jack's 9 V (3 x 2.9 = 8.7 V), it does not.
    let low = direct.replacen("cutoff_cell_v = 3.4", "cutoff_cell_v = 2.9", 1).replacen(
        "alarm_cell_v = 3.5",
        "alarm_cell_v = 3.0",
        1,
    );
    let (code, failed, _) = failing(&low);
    assert_eq!(code, Some(1));
    assert!(
        failed.contains(&"input range".to_string()) && failed.contains(&"low-voltage cutoff".to_string()),
        "{failed:?}"
    );
}

#[test]
fn a_wire_to_an_unknown_terminal_is_refused_with_its_path() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(&["kit", "wiring", "--kit", &kit_file(&dir, &mutated("to = \"fuse:a\"", "to = \"fuse:in\""))]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("power.wires[0].to = \"fuse:in\": not a terminal"), "{}", stderr(&o));
}

/// An element: its name, its attributes and its text.
type Element = (String, Vec<(String, String)>, String);

/// Every element of an SVG document, with its attributes; panics when it is not well-formed.
fn elements(svg: &str) -> Vec<Element> {
    use quick_xml::events::Event;
    let mut reader = quick_xml::Reader::from_str(svg);
    let mut out: Vec<Element> = Vec::new();
    loop {
        match reader.read_event().expect("well-formed XML") {
            Event::Start(e) | Event::Empty(e) => {
                let name = String::from_utf8(e.name().as_ref().to_vec()).unwrap();
                let attrs = e
                    .attributes()
                    .map(|a| {
                        let a = a.unwrap();
                        (String::from_utf8(a.key.as_ref().to_vec()).unwrap(), a.unescape_value().unwrap().to_string())
                    })
                    .collect();
                out.push((name, attrs, String::new()));
            }
            Event::Text(t) => {
                if let Some(last) = out.last_mut() {
                    last.2 += &t.unescape().unwrap();
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    out
}

fn attr<'a>(e: &'a Element, key: &str) -> Option<&'a str> {
    e.1.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
}

#[test]
fn the_wiring_diagram_shows_every_part_wire_and_verdict() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("wiring.svg");
    let o = run(&["kit", "wiring", "--svg", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let svg = std::fs::read_to_string(&path).unwrap();
    let els = elements(&svg);
    let kit = Kit::builtin();
    let parts: Vec<&str> =
        els.iter().filter(|e| attr(e, "class") == Some("part")).filter_map(|e| attr(e, "id")).collect();
    for d in ["battery", "alarm", "fuse", "switch", "dcdc", "jetson"] {
        assert!(parts.contains(&d), "{d} drawn: {parts:?}");
    }
    let wires: Vec<_> = els.iter().filter(|e| attr(e, "class") == Some("wire")).collect();
    assert_eq!(wires.len(), kit.power.wires.len());
    // Each wire in its colour (white drawn grey), and its gauge written next to it.
    let strokes: Vec<&str> = wires.iter().filter_map(|e| attr(e, "stroke")).collect();
    // By hand from bom/kit.toml: + lead pack-fuse-switch-converter and out+: 4 red; 2 black; the
    // balance lead white, drawn grey.
    assert_eq!(strokes.iter().filter(|s| **s == "red").count(), 4, "{strokes:?}");
    assert_eq!(strokes.iter().filter(|s| **s == "#b0b0b0").count(), 1, "{strokes:?}");
    assert_eq!(strokes.iter().filter(|s| **s == "black").count(), 2, "{strokes:?}");
    let text: String = els.iter().filter(|e| e.0 == "text").map(|e| e.2.clone() + "\n").collect();
    for needle in [
        "14 AWG red, 100 mm",
        "XT60 (female | male)",
        "DC barrel 5.5x2.5 (male | female)",
        "Fuse 5 A",
        "peak draw 3.40 A",
    ] {
        assert!(text.contains(needle), "{needle} in the diagram:\n{text}");
    }
    let checks: Vec<_> = els.iter().filter(|e| attr(e, "class") == Some("check")).collect();
    assert_eq!(checks.len(), pepper_kit::kit::power::checks(&kit).len());
    assert!(checks.iter().all(|c| c.2.starts_with("ok: ")));

    // A broken circuit is drawn with its failure in red.
    let bad = kit_file(&dir, &mutated("fuse_a = 5.0", "fuse_a = 3.0"));
    let o = run(&["kit", "wiring", "--kit", &bad, "--svg", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "without --check the diagram is drawn: {}", stderr(&o));
    let els = elements(&std::fs::read_to_string(&path).unwrap());
    let failed: Vec<_> = els.iter().filter(|e| attr(e, "class") == Some("check") && e.2.starts_with("FAIL")).collect();
    assert_eq!(failed.len(), 1);
    assert_eq!(attr(failed[0], "fill"), Some("#c00000"));
    assert!(failed[0].2.contains("fuse carries the load"));
}

#[test]
fn the_guides_wiring_picture_is_the_shipped_kits() {
    let shipped = std::fs::read_to_string(root().join("docs/img/wiring.svg")).expect("docs/img/wiring.svg");
    assert_eq!(
        shipped,
        pepper_kit::bom::wiring::svg(&Kit::builtin()),
        "docs/img/wiring.svg is stale: run `pepper-kit kit wiring --svg docs/img/wiring.svg`"
    );
}
