//! The battery circuit as data and its safety checks: the wires from the LiPo pack through
//! the fuse, the switch and the DC-DC converter to the Jetson's DC jack, the cell alarm on
//! the balance lead, and the protection settings (cutoff, fuse, switch).
//!
//! The checks compare the circuit with rules that do not come from the circuit itself:
//! connector genders by family (RC packs carry the female XT60; the developer kit carries the
//! barrel jack), wire ampacity by gauge, a fuse's continuous-current derating, the input
//! ranges of the converter and of the Jetson, and the load the kit's power modes, the camera's
//! peak and the board's extras put on the pack at its cutoff voltage. The circuit is checked
//! as a graph: each net is traced through the pass-through parts (fuse, switch), so a fuse
//! wired in the negative lead, a switch that does not interrupt the feed, or a short between
//! the pack's terminals is found from the wires, not from a flag.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::Kit;

/// The parts a wire may end at, with their terminals. `fuse` and `switch` pass current from
/// terminal `a` to `b` (the switch when on).
pub const DEVICES: &[(&str, &[&str])] = &[
    ("battery", &["+", "-", "balance"]),
    ("alarm", &["balance"]),
    ("fuse", &["a", "b"]),
    ("switch", &["a", "b"]),
    ("dcdc", &["in+", "in-", "out+", "out-"]),
    ("jetson", &["dc+", "dc-"]),
];

/// The parts that conduct from one terminal to the other.
const PASS_THROUGH: &[&str] = &["fuse", "switch"];

/// Connector families: which side carries the female half, the rating, and why.
pub const CONNECTORS: &[ConnectorRule] = &[
    ConnectorRule {
        family: "XT60",
        female_on: End::Source,
        rating_a: 30.0,
        why: "RC packs carry the female XT60, so the charged side's contacts are shrouded; the load's lead needs the male (AMASS XT60: 30 A continuous)",
    },
    ConnectorRule {
        family: "DC barrel 5.5x2.5",
        female_on: End::Load,
        rating_a: 5.0,
        why: "the developer kit carries the 5.5 x 2.5 mm jack, so the converter's lead needs the plug (barrel plugs are commonly rated 5 A)",
    },
    ConnectorRule {
        family: "JST-XH balance",
        female_on: End::Source,
        rating_a: 3.0,
        why: "the pack's balance lead ends in a JST-XH housing that plugs onto the alarm's pins",
    },
];

/// Continuous ampacity of copper wire by AWG, chassis wiring (single wire in free air): the
/// table reproduced by PowerStream from the Handbook of Electronic Tables and Formulas. Packed
/// into a closed box the wire runs warmer, so [`Power::fuse_a`] must stay below it with room.
pub const AMPACITY_A: &[(u32, f64)] =
    &[(10, 55.0), (12, 41.0), (14, 32.0), (16, 22.0), (18, 16.0), (20, 11.0), (22, 7.0), (24, 3.5), (26, 2.2)];

/// The cutoff window the kit aims for, per cell: below 3.3 V a LiPo cell is near empty under
/// load, above 3.5 V much of its capacity is left unused (issue 11, and the alarms' 3.3 V default).
pub const CUTOFF_WINDOW_CELL_V: [f64; 2] = [3.3, 3.5];

/// One end of a connector.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum End {
    /// The side the energy comes from (the pack, the converter's output).
    Source,
    /// The side it goes to.
    Load,
}

/// What a connector family requires.
#[derive(Clone, Copy, Debug)]
pub struct ConnectorRule {
    pub family: &'static str,
    pub female_on: End,
    pub rating_a: f64,
    pub why: &'static str,
}

/// A connector's half at one end of a wire.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Gender {
    Male,
    Female,
}

impl Gender {
    pub fn as_str(self) -> &'static str {
        match self {
            Gender::Male => "male",
            Gender::Female => "female",
        }
    }
}

/// Where the switch sits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SwitchPlace {
    /// In the box's outer wall, reachable with the lids closed.
    OutsideWall,
    /// Inside a compartment.
    Inside,
}

/// A connector between the two ends of a wire: the half at the `from` end and at the `to` end.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Connector {
    pub family: String,
    pub from_gender: Gender,
    pub to_gender: Gender,
}

/// One wire: from the source side `device:terminal` to the load side.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wire {
    pub from: String,
    pub to: String,
    pub awg: u32,
    pub colour: String,
    pub length_mm: f64,
    /// The connector the wire is plugged through, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub connector: Option<Connector>,
}

/// The battery circuit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Power {
    pub estimate: bool,
    pub source: String,
    /// Per-cell voltage where the converter's input undervoltage lockout cuts the load.
    pub cutoff_cell_v: f64,
    /// Per-cell voltage where the cell alarm sounds (at or above the cutoff).
    pub alarm_cell_v: f64,
    /// The fuse's rating.
    pub fuse_a: f64,
    /// The fraction of its rating a fuse may carry continuously.
    pub fuse_derating: f64,
    pub switch_rating_a: f64,
    pub switch_place: SwitchPlace,
    /// The snap-in switch's panel cut-out `[width, height]`, its body's depth behind the panel,
    /// its bezel `[width, height]` on the outside, and the panel thicknesses its clips hold
    /// `[min, max]` (the switch maker's drawing).
    pub switch_cutout_mm: [f64; 2],
    pub switch_depth_mm: f64,
    pub switch_bezel_mm: [f64; 2],
    pub switch_panel_mm: [f64; 2],
    /// The developer kit's DC input range `[min, max]` and its maximum current.
    pub jetson_input_v: [f64; 2],
    pub jetson_input_max_a: f64,
    /// The pack feeds the Jetson's jack directly, without the converter.
    pub direct_feed: bool,
    pub wires: Vec<Wire>,
}

/// One safety check of the circuit.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PowerCheck {
    pub name: &'static str,
    pub ok: bool,
    pub detail: String,
}

/// A terminal `device:terminal`, split.
pub fn terminal(end: &str) -> Option<(&str, &str)> {
    let (d, t) = end.split_once(':')?;
    let known = DEVICES.iter().find(|(name, _)| *name == d)?;
    known.1.contains(&t).then_some((d, t))
}

/// The wire's ampacity by gauge, `None` for a gauge outside the table.
pub fn ampacity_a(awg: u32) -> Option<f64> {
    AMPACITY_A.iter().find(|(g, _)| *g == awg).map(|(_, a)| *a)
}

/// The rule of a connector family.
pub fn connector_rule(family: &str) -> Option<&'static ConnectorRule> {
    CONNECTORS.iter().find(|r| r.family == family)
}

/// The highest continuous current the pack delivers, in amperes: the most demanding power mode
/// plus the board's extras and the camera's peak, through the converter at its worst
/// efficiency (or straight, when the pack feeds the jack), at the cutoff voltage.
pub fn peak_pack_current_a(kit: &Kit) -> f64 {
    let mode = kit.jetson.power_modes.iter().map(|m| m.power_w).fold(0.0, f64::max);
    let load_w = mode + kit.jetson.extras_worst_w + kit.camera.power_w_peak;
    let efficiency = if kit.power.direct_feed { 1.0 } else { kit.dcdc.efficiency_worst };
    load_w / efficiency / cutoff_pack_v(kit)
}

/// The pack voltage at the cutoff.
pub fn cutoff_pack_v(kit: &Kit) -> f64 {
    f64::from(kit.battery.cells) * kit.power.cutoff_cell_v
}

/// Union-find over terminals: the nets of the circuit.
struct Nets(BTreeMap<String, String>);

impl Nets {
    fn new(kit: &Kit, open: Option<&str>) -> Nets {
        let mut nets = Nets(BTreeMap::new());
        for w in &kit.power.wires {
            nets.join(&w.from, &w.to);
        }
        for device in PASS_THROUGH.iter().filter(|d| Some(**d) != open) {
            nets.join(&format!("{device}:a"), &format!("{device}:b"));
        }
        nets
    }
    fn root(&mut self, t: &str) -> String {
        let parent = self.0.get(t).cloned().unwrap_or_else(|| t.to_string());
        if parent == t {
            return parent;
        }
        let r = self.root(&parent);
        self.0.insert(t.to_string(), r.clone());
        r
    }
    fn join(&mut self, a: &str, b: &str) {
        let (ra, rb) = (self.root(a), self.root(b));
        if ra != rb {
            self.0.insert(ra, rb);
        }
    }
    fn same(&mut self, a: &str, b: &str) -> bool {
        self.root(a) == self.root(b)
    }
}

/// Every safety check of the kit's battery circuit.
pub fn checks(kit: &Kit) -> Vec<PowerCheck> {
    let p = &kit.power;
    let mut out = Vec::new();
    let mut check = |name: &'static str, ok: bool, detail: String| out.push(PowerCheck { name, ok, detail });

    // The feed: where the pack's + and - must arrive, with and without the converter.
    let (feed_plus, feed_minus) = if p.direct_feed { ("jetson:dc+", "jetson:dc-") } else { ("dcdc:in+", "dcdc:in-") };
    let mut closed = Nets::new(kit, None);
    let fed = closed.same("battery:+", feed_plus) && closed.same("battery:-", feed_minus);
    check(
        "polarity",
        fed && (p.direct_feed || (closed.same("dcdc:out+", "jetson:dc+") && closed.same("dcdc:out-", "jetson:dc-"))),
        format!(
            "battery + to {feed_plus}, - to {feed_minus}{}",
            if p.direct_feed {
                String::new()
            } else {
                ", converter out+ to the jack's centre pin, out- to its sleeve".into()
            }
        ),
    );
    let shorted = closed.same("battery:+", "battery:-")
        || (!p.direct_feed && closed.same("dcdc:out+", "dcdc:out-"))
        || closed.same("jetson:dc+", "jetson:dc-");
    check("no short", !shorted, "no wire joins a source's + and - (pack, converter output, jack)".into());
    for part in PASS_THROUGH {
        let mut open = Nets::new(kit, Some(part));
        let interrupts = fed && !open.same("battery:+", feed_plus);
        let name = if *part == "fuse" { "fuse in the feed" } else { "switch in the feed" };
        check(
            name,
            interrupts,
            format!("opening the {part} must cut battery + from {feed_plus} (it is wired in the pack's + lead)"),
        );
    }
    let fuse_first = p.wires.iter().any(|w| w.from == "battery:+" && w.to.starts_with("fuse:"));
    check("fuse next to the pack", fuse_first, "the first wire from battery:+ goes to the fuse".into());

    let current = peak_pack_current_a(kit);
    let carries = p.fuse_a * p.fuse_derating;
    check(
        "fuse carries the load",
        carries >= current,
        format!(
            "peak draw {current:.2} A at the {:.1} V cutoff; a {} A fuse carries {carries:.2} A continuously ({:.0} % of its rating)",
            cutoff_pack_v(kit),
            p.fuse_a,
            p.fuse_derating * 100.0
        ),
    );
    let mut wire_problems = Vec::new();
    let mut connector_problems = Vec::new();
    let jack_current = kit.jetson.power_modes.iter().map(|m| m.power_w).fold(0.0, f64::max) + kit.jetson.extras_worst_w;
    for w in &p.wires {
        // Upstream of the converter the fuse limits the current; downstream the converter does.
        let downstream = !p.direct_feed && (w.from.starts_with("dcdc:out") || w.to.starts_with("jetson:"));
        let limit = if downstream { jack_current / kit.dcdc.output_v } else { p.fuse_a };
        let balance = w.from.ends_with(":balance");
        match ampacity_a(w.awg) {
            None => wire_problems.push(format!("{} -> {}: {} AWG is not in the ampacity table", w.from, w.to, w.awg)),
            Some(a) if !balance && a < limit => wire_problems.push(format!(
                "{} -> {}: {} AWG carries {a} A, less than the {limit:.1} A {}",
                w.from,
                w.to,
                w.awg,
                if downstream { "the converter delivers" } else { "the fuse lets through" }
            )),
            Some(_) => {}
        }
        if let Some(c) = &w.connector {
            match connector_rule(&c.family) {
                None => {
                    connector_problems.push(format!("{} -> {}: unknown connector family {:?}", w.from, w.to, c.family))
                }
                Some(rule) => {
                    let (source, load) = (c.from_gender, c.to_gender);
                    if source == load {
                        connector_problems.push(format!(
                            "{} -> {}: both halves of the {} are {:?}: they do not mate",
                            w.from, w.to, rule.family, source
                        ));
                    } else {
                        let female = if source == Gender::Female { End::Source } else { End::Load };
                        if female != rule.female_on {
                            connector_problems.push(format!(
                                "{} -> {}: the {} has its female half on the {:?} side: {}",
                                w.from, w.to, rule.family, female, rule.why
                            ));
                        }
                    }
                    if !balance && rule.rating_a < limit {
                        connector_problems.push(format!(
                            "{} -> {}: the {} is rated {} A, less than {limit:.1} A",
                            w.from, w.to, rule.family, rule.rating_a
                        ));
                    }
                }
            }
        }
    }
    check(
        "wire gauge",
        wire_problems.is_empty(),
        if wire_problems.is_empty() {
            "every wire carries what its fuse or converter lets through (ampacity table, chassis wiring)".to_string()
        } else {
            wire_problems.join("; ")
        },
    );
    check(
        "connectors",
        connector_problems.is_empty(),
        if connector_problems.is_empty() {
            "every connector's halves mate, with the female half where its family puts it".into()
        } else {
            connector_problems.join("; ")
        },
    );
    check(
        "switch rating",
        p.switch_rating_a >= p.fuse_a,
        format!("the {} A switch must carry what the {} A fuse lets through", p.switch_rating_a, p.fuse_a),
    );
    check(
        "switch reachable",
        p.switch_place == SwitchPlace::OutsideWall,
        "the switch sits in the box's outer wall, reachable with the lids closed (shut the Jetson down first: `sudo poweroff`)"
            .into(),
    );
    let [lo, hi] = CUTOFF_WINDOW_CELL_V;
    check(
        "low-voltage cutoff",
        (lo..=hi).contains(&p.cutoff_cell_v) && p.cutoff_cell_v > kit.battery.cell_min_v,
        format!(
            "the converter's undervoltage lockout at {:.2} V per cell ({:.1} V for the pack), within {lo}-{hi} V and above the cells' {} V minimum",
            p.cutoff_cell_v,
            cutoff_pack_v(kit),
            kit.battery.cell_min_v
        ),
    );
    let alarm_wired = p.wires.iter().any(|w| w.from == "battery:balance" && w.to == "alarm:balance");
    check(
        "low-voltage alarm",
        alarm_wired && p.alarm_cell_v >= p.cutoff_cell_v,
        format!(
            "a cell alarm on the balance lead sounds at {:.2} V per cell, before the {:.2} V cutoff",
            p.alarm_cell_v, p.cutoff_cell_v
        ),
    );
    let pack = [cutoff_pack_v(kit), kit.battery.max_v()];
    let (range_ok, range) = if p.direct_feed {
        let [a, b] = p.jetson_input_v;
        (pack[0] >= a && pack[1] <= b, format!("the jack takes {a}-{b} V"))
    } else {
        let [a, b] = kit.dcdc.input_v;
        let [ja, jb] = p.jetson_input_v;
        let out_v = kit.dcdc.output_v;
        (
            pack[0] >= a && pack[1] <= b && (ja..=jb).contains(&out_v),
            format!("the converter takes {a}-{b} V and gives {out_v} V; the jack takes {ja}-{jb} V"),
        )
    };
    check(
        "input range",
        range_ok,
        format!("the pack spans {:.1}-{:.1} V from cutoff to full; {range}", pack[0], pack[1]),
    );
    let jack_a = jack_current / if p.direct_feed { pack[0] } else { kit.dcdc.output_v };
    check(
        "jack current",
        jack_a <= p.jetson_input_max_a,
        format!("{jack_a:.2} A into the jack at most, against its {} A", p.jetson_input_max_a),
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn terminals_are_split_and_unknown_ones_refused() {
        assert_eq!(terminal("dcdc:in+"), Some(("dcdc", "in+")));
        assert_eq!(terminal("dcdc:in"), None);
        assert_eq!(terminal("lamp:+"), None);
        assert_eq!(terminal("battery"), None);
    }

    #[test]
    fn peak_current_by_hand() {
        let kit = Kit::builtin();
        // MAXN_SUPER 24 W + 2 W extras + 3.5 W camera = 29.5 W, / 0.85 = 34.71 W at 3 x 3.4 V.
        let expected = 29.5 / 0.85 / (3.0 * 3.4);
        assert!((peak_pack_current_a(&kit) - expected).abs() < 1e-9, "{}", peak_pack_current_a(&kit));
    }

    #[test]
    fn the_nets_follow_pass_through_parts() {
        let kit = Kit::builtin();
        let mut closed = Nets::new(&kit, None);
        assert!(closed.same("battery:+", "dcdc:in+"));
        let mut open = Nets::new(&kit, Some("switch"));
        assert!(!open.same("battery:+", "dcdc:in+"));
        assert!(open.same("battery:+", "fuse:b"));
    }
}
