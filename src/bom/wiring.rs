//! The wiring diagram of the battery circuit as an SVG picture, drawn from the kit
//! description's `power` table in WireViz's manner: each part a box with its terminals, each
//! wire a line in its colour from the source side (left) to the load side (right), labelled
//! with its gauge and length and, where it is plugged, the connector with the gender of each
//! half. The safety checks' verdicts are printed under the picture, failures in red.

use std::collections::BTreeMap;
use std::fmt::Write;

use crate::kit::Kit;
use crate::kit::power::{self, DEVICES};

const COLUMN_STEP: f64 = 340.0;
const BOX_WIDTH: f64 = 170.0;
const TERMINAL_STEP: f64 = 40.0;
const ROW_GAP: f64 = 40.0;
const MARGIN: f64 = 30.0;
const TITLE_HEIGHT: f64 = 50.0;
const LINE_HEIGHT: f64 = 14.0;

/// A part's label lines.
fn label(kit: &Kit, device: &str) -> Vec<String> {
    let p = &kit.power;
    let text = match device {
        "battery" => kit.battery.name.clone(),
        "alarm" => format!("Cell alarm, sounds at {:.2} V per cell", p.alarm_cell_v),
        "fuse" => format!("Fuse {} A (blade, in the + lead)", p.fuse_a),
        "switch" => format!("Switch {} A, {}", p.switch_rating_a, place(p.switch_place)),
        "dcdc" => format!("{} ({} V out)", kit.dcdc.part_number, kit.dcdc.output_v),
        "jetson" => format!("{} DC jack", kit.jetson.part_number),
        other => other.to_string(),
    };
    wrap(&text, 26)
}

fn place(p: power::SwitchPlace) -> &'static str {
    match p {
        power::SwitchPlace::OutsideWall => "in the box's outer wall",
        power::SwitchPlace::Inside => "inside the box",
    }
}

/// Breaks `text` into lines of at most `width` characters at spaces.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for word in text.split_whitespace() {
        match lines.last_mut() {
            Some(l) if l.len() + 1 + word.len() <= width => {
                l.push(' ');
                l.push_str(word);
            }
            _ => lines.push(word.to_string()),
        }
    }
    lines
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// The stroke of a wire of `colour`: white is drawn light grey so that it shows on white.
fn stroke(colour: &str) -> &str {
    if colour.eq_ignore_ascii_case("white") { "#b0b0b0" } else { colour }
}

/// Where each part sits: its column (wires from the battery outwards) and row.
fn columns(kit: &Kit) -> BTreeMap<&'static str, (usize, usize)> {
    let used = |d: &str| {
        kit.power.wires.iter().any(|w| w.from.starts_with(&format!("{d}:")) || w.to.starts_with(&format!("{d}:")))
    };
    let mut column: BTreeMap<&'static str, usize> = BTreeMap::new();
    column.insert("battery", 0);
    // Longest path from the battery, over at most as many rounds as there are parts.
    for _ in 0..DEVICES.len() {
        for w in &kit.power.wires {
            let (Some((from, _)), Some((to, _))) = (power::terminal(&w.from), power::terminal(&w.to)) else { continue };
            let Some(&c) = column.get(from) else { continue };
            let to = DEVICES.iter().map(|(d, _)| *d).find(|d| *d == to).expect("a known device");
            if column.get(to).is_none_or(|&t| t < c + 1) && to != "battery" {
                column.insert(to, c + 1);
            }
        }
    }
    let mut rows: BTreeMap<usize, usize> = BTreeMap::new();
    let mut out = BTreeMap::new();
    for (device, _) in DEVICES.iter().filter(|(d, _)| used(d)) {
        let c = column.get(device).copied().unwrap_or(0);
        let r = rows.entry(c).or_insert(0);
        out.insert(*device, (c, *r));
        *r += 1;
    }
    out
}

/// The terminals drawn on the left (wires arrive) and right (wires leave) of `device`.
fn sides(kit: &Kit, device: &str) -> (Vec<String>, Vec<String>) {
    let mut left = Vec::new();
    let mut right = Vec::new();
    for w in &kit.power.wires {
        for (end, side) in [(&w.to, &mut left), (&w.from, &mut right)] {
            if let Some((d, t)) = power::terminal(end)
                && d == device
                && !side.contains(&t.to_string())
            {
                side.push(t.to_string());
            }
        }
    }
    (left, right)
}

/// Where a part's first terminal row starts, below its label.
fn terminals_top(kit: &Kit, device: &str) -> f64 {
    label(kit, device).len() as f64 * LINE_HEIGHT + 12.0
}

fn box_height(kit: &Kit, device: &str) -> f64 {
    let (l, r) = sides(kit, device);
    let terminals = l.len().max(r.len()) as f64;
    terminals_top(kit, device) + terminals * TERMINAL_STEP
}

/// The diagram.
pub fn svg(kit: &Kit) -> String {
    let places = columns(kit);
    let ncols = places.values().map(|(c, _)| c + 1).max().unwrap_or(1);
    // Row heights per column, to stack boxes.
    let mut tops: BTreeMap<&str, (f64, f64)> = BTreeMap::new();
    let mut col_bottom = vec![TITLE_HEIGHT + MARGIN; ncols];
    let mut ordered: Vec<_> = places.iter().collect();
    ordered.sort_by_key(|(_, (c, r))| (*c, *r));
    for (device, (c, _)) in &ordered {
        let x = MARGIN + *c as f64 * COLUMN_STEP;
        let y = col_bottom[*c];
        tops.insert(device, (x, y));
        col_bottom[*c] = y + box_height(kit, device) + ROW_GAP;
    }
    let checks = power::checks(kit);
    let diagram_bottom = col_bottom.iter().copied().fold(0.0, f64::max);
    let width = MARGIN * 2.0 + (ncols - 1) as f64 * COLUMN_STEP + BOX_WIDTH;
    let height = diagram_bottom + 20.0 + checks.len() as f64 * LINE_HEIGHT + MARGIN;
    let terminal_point = |end: &str, arriving: bool| -> Option<(f64, f64)> {
        let (d, t) = power::terminal(end)?;
        let (x, y) = *tops.get(d)?;
        let (l, r) = sides(kit, d);
        let list = if arriving { &l } else { &r };
        let i = list.iter().position(|n| n == t)? as f64;
        let ty = y + terminals_top(kit, d) + (i + 0.5) * TERMINAL_STEP;
        Some((if arriving { x } else { x + BOX_WIDTH }, ty))
    };

    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="{height:.0}" viewBox="0 0 {width:.0} {height:.0}" font-family="sans-serif" font-size="11">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let p = &kit.power;
    let title = format!(
        "Battery circuit: {} A fuse, {} A switch, cutoff {:.1} V ({:.2} V per cell), peak draw {:.2} A",
        p.fuse_a,
        p.switch_rating_a,
        power::cutoff_pack_v(kit),
        p.cutoff_cell_v,
        power::peak_pack_current_a(kit)
    );
    let _ = writeln!(s, r#"<text x="{MARGIN}" y="28" font-size="14" font-weight="bold">{}</text>"#, escape(&title));

    for w in &p.wires {
        let (Some((x1, y1)), Some((x2, y2))) = (terminal_point(&w.from, false), terminal_point(&w.to, true)) else {
            continue;
        };
        let mid = (x1 + x2) / 2.0;
        let _ = writeln!(
            s,
            r#"<path class="wire" d="M {x1:.1} {y1:.1} C {mid:.1} {y1:.1}, {mid:.1} {y2:.1}, {x2:.1} {y2:.1}" fill="none" stroke="{}" stroke-width="3"><title>{} to {}</title></path>"#,
            escape(stroke(&w.colour)),
            escape(&w.from),
            escape(&w.to)
        );
        // Labels above the wire's first, level stretch, just right of its source terminal.
        let lx = x1 + 10.0;
        let _ = writeln!(
            s,
            r#"<text x="{lx:.1}" y="{:.1}" font-size="10">{} AWG {}, {:.0} mm</text>"#,
            y1 - 18.0,
            w.awg,
            escape(&w.colour),
            w.length_mm
        );
        if let Some(c) = &w.connector {
            let _ = writeln!(
                s,
                r#"<text x="{lx:.1}" y="{:.1}" font-size="10" font-style="italic">{} ({} | {})</text>"#,
                y1 - 5.0,
                escape(&c.family),
                c.from_gender.as_str(),
                c.to_gender.as_str()
            );
        }
    }

    for (device, (x, y)) in &tops {
        let h = box_height(kit, device);
        let _ = writeln!(
            s,
            r##"<g class="part" id="{device}"><rect x="{x:.1}" y="{y:.1}" width="{BOX_WIDTH}" height="{h:.1}" rx="6" fill="#f4f4f4" stroke="#333"/>"##
        );
        for (i, line) in label(kit, device).iter().enumerate() {
            let _ = writeln!(
                s,
                r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-weight="bold">{}</text>"#,
                x + BOX_WIDTH / 2.0,
                y + 14.0 + i as f64 * LINE_HEIGHT,
                escape(line)
            );
        }
        let (l, r) = sides(kit, device);
        for (list, arriving) in [(&l, true), (&r, false)] {
            for t in list {
                if let Some((tx, ty)) = terminal_point(&format!("{device}:{t}"), arriving) {
                    let (anchor, dx) = if arriving { ("start", 6.0) } else { ("end", -6.0) };
                    let _ = writeln!(s, r##"<circle cx="{tx:.1}" cy="{ty:.1}" r="3" fill="#333"/>"##);
                    let _ = writeln!(
                        s,
                        r#"<text x="{:.1}" y="{:.1}" text-anchor="{anchor}">{}</text>"#,
                        tx + dx,
                        ty + 4.0,
                        escape(t)
                    );
                }
            }
        }
        let _ = writeln!(s, "</g>");
    }

    for (i, c) in checks.iter().enumerate() {
        let (mark, fill) = if c.ok { ("ok", "#2a7a2a") } else { ("FAIL", "#c00000") };
        let _ = writeln!(
            s,
            r#"<text class="check" x="{MARGIN}" y="{:.1}" fill="{fill}">{mark}: {}: {}</text>"#,
            diagram_bottom + 10.0 + i as f64 * LINE_HEIGHT,
            c.name,
            escape(&c.detail)
        );
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn words_wrap_at_spaces() {
        assert_eq!(wrap("LiPo 3S 2200 mAh 11.1 V, XT60", 12), ["LiPo 3S 2200", "mAh 11.1 V,", "XT60"]);
        assert_eq!(wrap("", 10), Vec::<String>::new());
    }

    #[test]
    fn parts_are_placed_outwards_from_the_battery() {
        let kit = Kit::builtin();
        let c = columns(&kit);
        assert_eq!(c["battery"].0, 0);
        assert!(c["fuse"].0 < c["switch"].0 && c["switch"].0 < c["dcdc"].0 && c["dcdc"].0 < c["jetson"].0, "{c:?}");
    }
}
