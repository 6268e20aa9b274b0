//! Fit checks on the solids themselves: the Jetson board and the battery (with the DC-DC
//! converter) fit their compartments with the printer's clearance on every side, the lids
//! close on the box without touching it and are screwed down with thread to spare, the battery
//! lifts out past the converter, the switch clips into its wall from outside, walls are at
//! least the minimum thickness, the
//! standoffs stand under the board's holes (NVIDIA's, from the kit, not the box's own), the
//! parts under the board are clear, every plug goes in through the I/O opening, the mount's
//! holes line up with the camera's and its saddle fits the head's crown. Each compares a part
//! with the bought part's data, so changing that data makes it fail.
//! Interferences are measured as intersection volumes of manifold-rs solids; holes are probed
//! with point-in-solid tests on the meshes.

use manifold_rs::Manifold;
use serde::Serialize;

use super::layout::{Aabb, BoxLayout, MountLayout};
use super::mesh::TriMesh;
use super::parts::{self, PartName, cuboid};
use crate::kit::Kit;

/// Intersection volumes below this (mm^3) count as touching, not overlapping.
const TOUCH_MM3: f64 = 1e-3;

/// Major diameters of the camera's threads (ISO M3; 1/4-20 UNC = 0.25 in).
const M3_MAJOR_MM: f64 = 3.0;
const QUARTER_20_MAJOR_MM: f64 = 6.35;

/// The least thread a screw must engage to hold: about three pitches of M3 (0.5 mm).
const MIN_ENGAGEMENT_MM: f64 = 1.5;

/// Probe step along a line, mm.
const PROBE_STEP_MM: f64 = 0.01;

/// Whether a screw of radius `r` passes: the mesh is empty on its axis and on a circle of
/// radius `r` around it; `at(d, cos, sin)` gives the point at distance `d` in that direction.
fn screw_passes(mesh: &TriMesh, at: impl Fn(f64, f64, f64) -> [f64; 3], r: f64) -> bool {
    (0..16).all(|k| {
        let t = k as f64 * std::f64::consts::TAU / 16.0;
        !mesh.contains(at(0.0, 1.0, 0.0)) && !mesh.contains(at(r, t.cos(), t.sin()))
    })
}

/// The length of the first stretch of material along a line, probing from `from` towards `to`
/// (`at(t)` is the point at parameter `t`): say the plate behind a counterbore.
fn solid_run(mesh: &TriMesh, at: impl Fn(f64) -> [f64; 3], from: f64, to: f64) -> f64 {
    let n = ((to - from).abs() / PROBE_STEP_MM) as usize;
    let dir = (to - from).signum();
    let p = |i: usize| from + dir * i as f64 * PROBE_STEP_MM;
    let start = (0..=n).find(|&i| mesh.contains(at(p(i))));
    match start {
        None => 0.0,
        Some(i0) => {
            let end = (i0..=n).find(|&i| !mesh.contains(at(p(i)))).unwrap_or(n);
            (end - i0) as f64 * PROBE_STEP_MM
        }
    }
}

/// How far the mesh is empty along a line from `from` towards `to`.
fn free_run(mesh: &TriMesh, at: impl Fn(f64) -> [f64; 3], from: f64, to: f64) -> f64 {
    let n = ((to - from).abs() / PROBE_STEP_MM) as usize;
    let dir = (to - from).signum();
    (0..=n).find(|&i| mesh.contains(at(from + dir * i as f64 * PROBE_STEP_MM))).unwrap_or(n) as f64 * PROBE_STEP_MM
}

/// The length of the BOM's screw whose name has `size` ("M3 x ") and `purpose`, in mm.
fn bom_screw_length(kit: &Kit, size: &str, purpose: &str) -> Option<f64> {
    let part = kit.parts.iter().find(|p| p.name.contains(size) && p.name.contains(purpose))?;
    let rest = &part.name[part.name.find(size)? + size.len()..];
    rest.split(|c: char| !(c.is_ascii_digit() || c == '.')).next()?.parse().ok()
}

/// One fit check's answer.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FitCheck {
    pub name: String,
    pub ok: bool,
    pub detail: String,
}

fn overlap(a: &Manifold, b: &Manifold) -> f64 {
    TriMesh::from_manifold(&a.intersection(b)).volume().abs()
}

fn moved(a: &Aabb, d: [f64; 3]) -> Aabb {
    Aabb::new([0, 1, 2].map(|i| a.min[i] + d[i]), [0, 1, 2].map(|i| a.max[i] + d[i]))
}

/// The largest overlap of `thing` with `solid` when moved by up to `c` along +-x and +-y.
fn worst_overlap_shifted(thing: &Aabb, solid: &Manifold, c: f64) -> f64 {
    [[0.0, 0.0], [c, 0.0], [-c, 0.0], [0.0, c], [0.0, -c]]
        .iter()
        .map(|[dx, dy]| overlap(&cuboid(&moved(thing, [*dx, *dy, 0.0])), solid))
        .fold(0.0, f64::max)
}

fn check(name: &str, ok: bool, detail: String) -> FitCheck {
    FitCheck { name: name.to_string(), ok, detail }
}

/// Every fit check for `kit`.
pub fn fit_checks(kit: &Kit) -> Vec<FitCheck> {
    let c = kit.printer.clearance_mm;
    let l = BoxLayout::new(kit);
    let box_s = parts::box_solid(kit);
    let lid_j = parts::lid_jetson_solid(kit);
    let lid_b = parts::lid_battery_solid(kit);
    let box_mesh = TriMesh::from_manifold(&box_s);
    let mut out = Vec::new();

    let board_hit = worst_overlap_shifted(&l.board, &box_s, c);
    out.push(check(
        "board_fits",
        board_hit < TOUCH_MM3,
        format!(
            "Jetson board {:.0} x {:.0} x {:.0} mm moved {c} mm either way overlaps the box by {board_hit:.3} mm^3",
            l.board.size()[0],
            l.board.size()[1],
            l.board.size()[2]
        ),
    ));
    let head = cuboid(&l.headroom);
    let head_hit = overlap(&head, &box_s) + overlap(&head, &lid_j);
    out.push(check(
        "heatsink_headroom",
        head_hit < TOUCH_MM3,
        format!(
            "{:.1} mm of free air above the board; overlap with box and lid {head_hit:.3} mm^3",
            l.headroom.size()[2]
        ),
    ));

    out.push(standoffs_under_holes(kit, &l, &box_mesh));
    out.push(board_underside_clear(kit, &l, &box_s));
    out.push(plugs_go_in(kit, &l, &box_s, &lid_j));

    let bat_hit = worst_overlap_shifted(&l.battery, &box_s, c);
    let dc_hit = worst_overlap_shifted(&l.dcdc, &box_s, c);
    let lid_hit = overlap(&cuboid(&l.battery), &lid_b) + overlap(&cuboid(&l.dcdc), &lid_b);
    let side_by_side = overlap(&cuboid(&l.battery), &cuboid(&l.dcdc));
    out.push(check(
        "battery_fits",
        bat_hit + dc_hit + lid_hit + side_by_side < TOUCH_MM3,
        format!(
            "battery {:?} mm and DC-DC {:?} mm moved {c} mm either way overlap the box by {:.3} mm^3, the lid by {lid_hit:.3} mm^3, each other by {side_by_side:.3} mm^3",
            kit.battery.size_mm, kit.dcdc.size_mm, bat_hit + dc_hit
        ),
    ));
    out.push(battery_lifts_out(kit, &l, &box_s));
    out.push(battery_held_down(kit, &l, &box_mesh, &lid_b));
    out.push(switch_fits(kit, &l, &box_s, &box_mesh, &lid_b));
    out.push(lids_screw_down(kit, &l, &box_mesh, &[&lid_j, &lid_b]));

    for (name, lid) in [("lid_jetson_fits", &lid_j), ("lid_battery_fits", &lid_b)] {
        let worst = [[0.0, 0.0], [c, 0.0], [-c, 0.0], [0.0, c], [0.0, -c]]
            .iter()
            .map(|[dx, dy]| overlap(&lid.translate(dx * 0.95, dy * 0.95, 0.0), &box_s))
            .fold(0.0, f64::max);
        out.push(check(
            name,
            worst < TOUCH_MM3,
            format!("lip moved {:.3} mm either way overlaps the box by {worst:.3} mm^3", 0.95 * c),
        ));
    }
    let lids_hit = overlap(&lid_j, &lid_b);
    out.push(check("lids_clear_each_other", lids_hit < TOUCH_MM3, format!("overlap {lids_hit:.3} mm^3")));

    out.push(walls(kit));
    out.extend(camera_checks(kit));

    let bed = kit.printer.bed_mm;
    let too_big: Vec<String> = PartName::ALL
        .iter()
        .filter_map(|p| {
            let (lo, hi) = TriMesh::from_manifold(&parts::print_solid(kit, *p)).bbox();
            let size = [0, 1, 2].map(|i| hi[i] - lo[i]);
            (0..3).any(|i| size[i] > bed[i]).then(|| format!("{} {:.0?}", p.as_str(), size))
        })
        .collect();
    out.push(check(
        "parts_fit_the_bed",
        too_big.is_empty(),
        if too_big.is_empty() {
            format!("every part fits the {:?} mm bed", bed)
        } else {
            format!("too big for the {:?} mm bed: {}", bed, too_big.join(", "))
        },
    ));
    out
}

/// How far the insert's bore may sit off the board's hole: the M2.5 screw's play in the
/// board's 2.7 mm hole plus a little the insert's knurl takes up when it is pressed in hot.
const INSERT_OFFSET_MM: f64 = 0.3;

/// Whether a heat-set insert of radius `r` has its bore at `at` (a vertical axis through it):
/// empty round the axis to within the insert's play, and walled beyond it.
fn insert_bore(mesh: &TriMesh, [x, y, z]: [f64; 3], r: f64) -> bool {
    let bore = screw_passes(mesh, |d, a, s| [x + d * a, y + d * s, z], r - INSERT_OFFSET_MM);
    bore && (0..8).all(|k| {
        let t = k as f64 * std::f64::consts::TAU / 8.0;
        mesh.contains([x + (r + 0.6) * t.cos(), y + (r + 0.6) * t.sin(), z])
    })
}

/// The standoffs stand under the board's holes (the vendor's `jetson.holes_mm`, not the box's
/// own `standoffs_mm`): the insert's bore is empty around each hole's axis and walled beyond it.
fn standoffs_under_holes(kit: &Kit, l: &BoxLayout, mesh: &TriMesh) -> FitCheck {
    let b = &kit.box_;
    let r = b.insert_hole_mm / 2.0;
    let z = l.board.min[2] - 1.0;
    let bad: Vec<String> = kit
        .jetson
        .holes_mm
        .iter()
        .filter(|&&hole| {
            let [x, y] = super::layout::board_to_box(&l.board, hole);
            !insert_bore(mesh, [x, y, z], r)
        })
        .map(|[x, y]| format!("[{x}, {y}]"))
        .collect();
    check(
        "standoffs_under_holes",
        bad.is_empty(),
        format!(
            "{} heat-set insert standoffs ({} mm bore) under the board's holes (jetson.holes_mm){}",
            kit.jetson.holes_mm.len(),
            b.insert_hole_mm,
            if bad.is_empty() { String::new() } else { format!("; no standoff under {}", bad.join(", ")) }
        ),
    )
}

/// The parts under the board (SSD, Wi-Fi card: `jetson.below_board_mm`) touch nothing: the
/// space under the board, less a ring around each hole, is free of the box.
fn board_underside_clear(kit: &Kit, l: &BoxLayout, box_s: &Manifold) -> FitCheck {
    let j = &kit.jetson;
    let under = Aabb::new(
        [l.board.min[0], l.board.min[1], l.board.min[2] - j.below_board_mm],
        [l.board.max[0], l.board.max[1], l.board.min[2]],
    );
    let keep = kit.box_.standoff_diameter_mm + 2.0 * kit.printer.clearance_mm;
    let rings = parts::union_all(j.holes_mm.iter().map(|&h| {
        let [x, y] = super::layout::board_to_box(&l.board, h);
        parts::cyl_z(x, y, under.min[2] - 1.0, under.max[2] + 1.0, keep)
    }));
    let hit = overlap(&cuboid(&under).difference(&rings), box_s);
    check(
        "board_underside_clear",
        hit < TOUCH_MM3,
        format!(
            "{} mm under the board for its SSD and Wi-Fi card; overlap with the box {hit:.3} mm^3",
            j.below_board_mm
        ),
    )
}

/// Every plug goes into its connector with the board in its bay and the lid on: its body,
/// from the board's edge out by its depth, touches neither the box nor the lid.
fn plugs_go_in(kit: &Kit, l: &BoxLayout, box_s: &Manifold, lid: &Manifold) -> FitCheck {
    let plugs = super::layout::plug_paths(kit, &l.board);
    let blocked: Vec<String> = plugs
        .iter()
        .zip(&kit.jetson.connectors)
        .filter_map(|(p, c)| {
            let hit = overlap(&cuboid(p), box_s) + overlap(&cuboid(p), lid);
            (hit >= TOUCH_MM3).then(|| format!("{} ({hit:.0} mm^3)", c.name))
        })
        .collect();
    check(
        "plugs_go_in",
        blocked.is_empty(),
        if blocked.is_empty() {
            format!("all {} plugs reach their connectors through the I/O opening", plugs.len())
        } else {
            format!("the box or the lid blocks the plug of: {}", blocked.join(", "))
        },
    )
}

/// The battery comes out for charging with the lid off and nothing else moved: its footprint,
/// from where it sits to above the lid, meets neither the box nor the converter.
fn battery_lifts_out(kit: &Kit, l: &BoxLayout, box_s: &Manifold) -> FitCheck {
    let b = &l.battery;
    let up = Aabb::new(b.min, [b.max[0], b.max[1], l.body.max[2] + kit.lids.thickness_mm + 10.0]);
    let (wall, converter) = (overlap(&cuboid(&up), box_s), overlap(&cuboid(&up), &cuboid(&l.dcdc)));
    check(
        "battery_lifts_out",
        wall + converter < TOUCH_MM3,
        format!(
            "the battery's way up and out overlaps the box by {wall:.3} mm^3 and the converter by {converter:.3} mm^3"
        ),
    )
}

/// The switch (`power.switch_*`, its maker's drawing) clips into its wall from outside: the
/// cut-out is open over its whole size, the wall around it is as thick as the clips hold, the
/// bezel lies on flat wall with nothing outside in its way, and the body behind the wall
/// touches nothing (the box, the battery, the converter, the lid).
fn switch_fits(kit: &Kit, l: &BoxLayout, box_s: &Manifold, mesh: &TriMesh, lid: &Manifold) -> FitCheck {
    let p = &kit.power;
    let cut = &l.switch_cutout;
    let [_, sy, sz] = cut.centre();
    let (hy, hz) = (p.switch_cutout_mm[0] / 2.0, p.switch_cutout_mm[1] / 2.0);
    let grid = |hy: f64, hz: f64| {
        (0..=8).flat_map(move |i| {
            (0..=8).map(move |k| (sy - hy + 2.0 * hy * i as f64 / 8.0, sz - hz + 2.0 * hz * k as f64 / 8.0))
        })
    };
    // Through the wall, a hair inside the cut-out's outline.
    let x_mid = kit.box_.wall_mm / 2.0;
    let open = grid(hy - 0.05, hz - 0.05).all(|(y, z)| !mesh.contains([x_mid, y, z]));
    // The wall the clips grip, measured beside the cut-out, and the bezel's ring of wall.
    let [by, bz] = p.switch_bezel_mm.map(|v| v / 2.0);
    let ring: Vec<(f64, f64)> =
        grid(by - 0.05, bz - 0.05).filter(|(y, z)| (y - sy).abs() > hy + 0.2 || (z - sz).abs() > hz + 0.2).collect();
    let thickness = solid_run(mesh, |x| [x, sy, sz + (hz + bz) / 2.0], -1.0, 10.0);
    let flat = ring.iter().all(|&(y, z)| mesh.contains([0.05, y, z]) && !mesh.contains([-0.05, y, z]));
    let [lo, hi] = p.switch_panel_mm;
    let clips = (lo..=hi).contains(&thickness);
    let body = cuboid(&l.switch_body);
    let hits: Vec<String> = [
        ("the box", overlap(&body, box_s)),
        ("the battery", overlap(&body, &cuboid(&l.battery))),
        ("the converter", overlap(&body, &cuboid(&l.dcdc))),
        ("the battery lid", overlap(&body, lid)),
        ("anything outside the bezel", overlap(&cuboid(&l.switch_bezel), box_s)),
    ]
    .into_iter()
    .filter(|(_, v)| *v >= TOUCH_MM3)
    .map(|(n, v)| format!("{n} ({v:.1} mm^3)"))
    .collect();
    let ok = open && clips && flat && hits.is_empty();
    let mut detail = format!(
        "{:?} mm cut-out {}, in {thickness:.2} mm of wall (its clips hold {lo}-{hi} mm), bezel {} flat wall",
        p.switch_cutout_mm,
        if open { "open" } else { "blocked" },
        if flat { "on" } else { "not on" }
    );
    if !hits.is_empty() {
        detail += &format!("; its {} mm deep body hits {}", p.switch_depth_mm, hits.join(", "));
    }
    check("switch_fits", ok, detail)
}

/// Each lid screws down: at every corner boss a screw of the BOM's length passes the plate
/// (measured on the lid), its tip engages the BOM's insert by at least three pitches without
/// reaching the bottom of the insert's bore (measured on the box), and the bore holds the
/// insert.
/// The battery is held down on a robot that moves: the lid's foam pad (lids.battery_pad_mm) is
/// squeezed within lids.battery_pad_squeeze by every pack height of battery.height_range_mm.
/// The floor is measured on the box mesh and the lid's underside on the lid mesh, at points
/// across the pack's top; each must have plate above it for the pad to stick to (no vent).
fn battery_held_down(kit: &Kit, l: &BoxLayout, box_mesh: &TriMesh, lid: &Manifold) -> FitCheck {
    let lid_mesh = TriMesh::from_manifold(lid);
    let b = &l.battery;
    let [low, high] = kit.battery.height_range_mm;
    let pad = kit.lids.battery_pad_mm;
    let [least, most] = kit.lids.battery_pad_squeeze;
    let mid_z = (b.min[2] + b.max[2]) / 2.0;
    let ceiling = l.body.max[2] + kit.lids.thickness_mm + 1.0;
    let (mut gaps, mut bare) = (Vec::new(), Vec::new());
    // A 3 x 3 grid over the pack's top, 5 mm in from its edges.
    for fx in [0.0, 0.5, 1.0] {
        for fy in [0.0, 0.5, 1.0] {
            let x = b.min[0] + 5.0 + fx * (b.size()[0] - 10.0);
            let y = b.min[1] + 5.0 + fy * (b.size()[1] - 10.0);
            let floor = mid_z - free_run(box_mesh, |z| [x, y, z], mid_z, 0.0);
            let up = free_run(&lid_mesh, |z| [x, y, z], mid_z, ceiling);
            if mid_z + up >= ceiling - PROBE_STEP_MM {
                bare.push(format!("[{x:.0}, {y:.0}]"));
            } else {
                gaps.push(mid_z + up - floor);
            }
        }
    }
    if !bare.is_empty() {
        return check(
            "battery_held_down",
            false,
            format!("no lid over the battery at {} for the foam pad to stick to", bare.join(", ")),
        );
    }
    // The pad meets the pack first where the lid comes lowest.
    let gap = gaps.iter().copied().fold(f64::INFINITY, f64::min);
    let squeeze = |h: f64| (pad - (gap - h)) / pad;
    let (loose, tight) = (squeeze(low), squeeze(high));
    let ok = loose >= least && tight <= most;
    check(
        "battery_held_down",
        ok,
        format!(
            "{gap:.1} mm from the floor to the battery lid: the {pad} mm foam pad is squeezed {:.0} % by a {low} mm pack to {:.0} % by a {high} mm one (lids.battery_pad_squeeze {:.0}-{:.0} %)",
            loose * 100.0,
            tight * 100.0,
            least * 100.0,
            most * 100.0
        ),
    )
}

fn lids_screw_down(kit: &Kit, l: &BoxLayout, box_mesh: &TriMesh, lids: &[&Manifold]) -> FitCheck {
    let top = l.body.max[2];
    let screw = bom_screw_length(kit, "M3 x ", "lids");
    let insert = bom_screw_length(kit, "M3 x ", "lid bosses");
    let (Some(screw), Some(insert)) = (screw, insert) else {
        return check(
            "lids_screw_down",
            false,
            "the BOM names no \"M3 x L (lids ...)\" screw or no \"M3 x L ... (in the lid bosses)\" insert".into(),
        );
    };
    let r_bore = kit.box_.lid_insert_hole_mm / 2.0;
    let mut bad = Vec::new();
    let mut worst_engagement = f64::INFINITY;
    for (lid, layout) in lids.iter().zip([&l.lid_jetson, &l.lid_battery]) {
        let lid_mesh = TriMesh::from_manifold(lid);
        for &[x, y] in &layout.screws {
            let z_plate = top + kit.lids.thickness_mm / 2.0;
            let passes = screw_passes(&lid_mesh, |d, a, s| [x + d * a, y + d * s, z_plate], M3_MAJOR_MM / 2.0);
            // The plate under the head, beside the hole.
            let beside = x + kit.lids.screw_clearance_mm / 2.0 + 1.0;
            let plate = solid_run(&lid_mesh, |z| [beside, y, z], top + kit.lids.thickness_mm + 1.0, top - 1.0);
            let bore_ok = insert_bore(box_mesh, [x, y, top - 1.0], r_bore);
            let depth = free_run(box_mesh, |z| [x, y, z], top + 0.01, 0.0);
            let tip = screw - plate;
            let engagement = tip.min(insert);
            worst_engagement = worst_engagement.min(engagement);
            let mut why = Vec::new();
            if !passes {
                why.push("no hole in the lid".to_string());
            }
            if !bore_ok {
                why.push("no walled insert bore in the box".to_string());
            }
            if engagement < MIN_ENGAGEMENT_MM {
                why.push(format!("the screw engages {engagement:.1} mm of thread"));
            }
            if tip > depth - 0.2 || insert > depth {
                why.push(format!(
                    "the {depth:.1} mm bore is too shallow for a {insert} mm insert and a {tip:.1} mm tip"
                ));
            }
            if !why.is_empty() {
                bad.push(format!("[{x:.1}, {y:.1}]: {}", why.join(", ")));
            }
        }
    }
    let n = l.lid_jetson.screws.len() + l.lid_battery.screws.len();
    check(
        "lids_screw_down",
        bad.is_empty(),
        if bad.is_empty() {
            format!(
                "{n} M3 x {screw} screws hold the lids, each engaging at least {worst_engagement:.1} mm of a {insert} mm insert"
            )
        } else {
            format!("lid screws (M3 x {screw}, inserts {insert} mm): {}", bad.join("; "))
        },
    )
}

/// Every wall of every part against `printer.min_wall_mm`.
pub fn wall_thicknesses(kit: &Kit) -> Vec<(&'static str, f64)> {
    let b = &kit.box_;
    let m = &kit.mount;
    let l = &kit.lids;
    vec![
        ("box.wall_mm", b.wall_mm),
        ("box.floor_mm", b.floor_mm),
        ("box.partition_mm", b.partition_mm),
        ("box standoff wall around an insert", (b.standoff_diameter_mm - b.insert_hole_mm) / 2.0),
        ("box floor under an insert", b.floor_mm + b.standoff_height_mm - b.insert_depth_mm),
        ("box lid boss around an insert", (b.lid_boss_diameter_mm - b.lid_insert_hole_mm) / 2.0),
        ("box strap ear beside its slot", 2.0 * b.wall_mm),
        ("lids.thickness_mm", l.thickness_mm),
        ("lids.lip_wall_mm", l.lip_wall_mm),
        ("mount.base_thickness_mm", m.base_thickness_mm),
        ("mount.upright_thickness_mm", m.upright_thickness_mm),
        ("mount upright behind an M3 counterbore", m.upright_thickness_mm - m.m3_counterbore_depth_mm),
        ("mount base above the tripod counterbore", m.base_thickness_mm - m.tripod_counterbore_depth_mm),
        (
            "mount upright beside an M3 counterbore",
            m.width_mm / 2.0 - m.camera_screw_spacing_mm / 2.0 - m.m3_counterbore_diameter_mm / 2.0,
        ),
        ("mount gusset", m.base_thickness_mm / 2.0),
    ]
}

fn walls(kit: &Kit) -> FitCheck {
    let min = kit.printer.min_wall_mm;
    let all = wall_thicknesses(kit);
    let thin: Vec<String> = all.iter().filter(|(_, t)| *t < min).map(|(n, t)| format!("{n} = {t:.2} mm")).collect();
    let thinnest = all.iter().map(|(_, t)| *t).fold(f64::INFINITY, f64::min);
    check(
        "walls_at_least_min_wall",
        thin.is_empty(),
        if thin.is_empty() {
            format!("{} walls, thinnest {thinnest:.2} mm >= {min} mm", all.len())
        } else {
            format!("thinner than {min} mm: {}", thin.join(", "))
        },
    )
}

fn camera_checks(kit: &Kit) -> Vec<FitCheck> {
    let l = MountLayout::new(kit);
    let m = &kit.mount;
    let mount = parts::camera_mount_solid(kit);
    let mesh = TriMesh::from_manifold(&mount);
    let cam_hit = overlap(&cuboid(&l.camera), &mount);
    let mut out = vec![check(
        "camera_seats_on_mount",
        cam_hit < TOUCH_MM3,
        format!("camera body overlaps the mount by {cam_hit:.3} mm^3"),
    )];

    // The camera's own holes, from its data (the mount is built from its own design values):
    // a screw must pass where the camera's thread is, so the mesh must be empty on a circle of
    // the screw's radius around the camera's hole axis, and walled beyond the clearance.
    let cam = &kit.camera;
    let s = cam.rear_hole_spacing_mm / 2.0;
    let hz = l.camera.min[2] + cam.rear_hole_height_mm;
    let back = l.upright.min[0];
    let probe_x = back + m.m3_counterbore_depth_mm + (m.upright_thickness_mm - m.m3_counterbore_depth_mm) / 2.0;
    let mut bad = Vec::new();
    for y in [-s, s] {
        let passes = screw_passes(&mesh, |d, a, b| [probe_x, y + d * a, hz + d * b], M3_MAJOR_MM / 2.0);
        let walled = mesh.contains([probe_x, y + m.m3_clearance_mm / 2.0 + 0.4, hz]);
        if !(passes && walled) {
            bad.push(format!("M3 at y = {y:+.1} mm"));
        }
    }
    let tx = cam.size_mm[0] - cam.tripod_from_front_mm;
    let tz = m.base_thickness_mm - 0.5;
    if !screw_passes(&mesh, |d, a, b| [tx + d * a, d * b, tz], QUARTER_20_MAJOR_MM / 2.0)
        || !mesh.contains([tx + m.tripod_counterbore_diameter_mm / 2.0 + 0.4, 0.0, tz])
    {
        bad.push("1/4-20".to_string());
    }
    out.push(check(
        "camera_holes_line_up",
        bad.is_empty(),
        if bad.is_empty() {
            format!(
                "an M3 screw passes at the camera's two threads {:.1} mm apart, {:.1} mm above the shelf, and a 1/4-20 at {:.1} mm behind its front",
                cam.rear_hole_spacing_mm, cam.rear_hole_height_mm, cam.tripod_from_front_mm
            )
        } else {
            format!("a screw does not pass where the camera's thread is: {}", bad.join(", "))
        },
    ));

    // The M3 screws of the BOM: the plate they clamp, measured on the mesh beside the hole
    // (between the clearance and the counterbore), and how deep they then go into the camera.
    let ring = (m.m3_clearance_mm + m.m3_counterbore_diameter_mm) / 4.0;
    let grip = solid_run(&mesh, |x| [x, s + ring, hz], back - 1.0, 0.5);
    let m3 = match bom_screw_length(kit, "M3 x ", "(camera to mount)") {
        None => (false, "the BOM has no \"Screw M3 x L (camera to mount)\" line".to_string()),
        Some(len) => {
            let depth = len - grip;
            (
                depth >= MIN_ENGAGEMENT_MM && depth <= cam.rear_hole_max_insertion_mm,
                format!(
                    "M3 x {len:.0} through {grip:.2} mm of plate goes {depth:.2} mm into the camera (needs {MIN_ENGAGEMENT_MM}-{} mm)",
                    cam.rear_hole_max_insertion_mm
                ),
            )
        }
    };
    out.push(check("m3_screw_length", m3.0, m3.1));

    // The 1/4-20 screw's head must sink into its counterbore (else the mount rocks on it), and
    // the screw must reach the camera's thread without bottoming out.
    let cb_ring = (m.tripod_clearance_mm + m.tripod_counterbore_diameter_mm) / 4.0;
    let floor = solid_run(&mesh, |z| [tx + cb_ring, 0.0, z], -1.0, m.base_thickness_mm + 0.5);
    let depth = m.base_thickness_mm - floor;
    let radius = free_run(&mesh, |r| [tx + r, 0.0, depth / 2.0], 0.0, m.base_thickness_mm * 4.0);
    let (head_d, head_h, len) =
        (m.tripod_screw_head_diameter_mm, m.tripod_screw_head_height_mm, m.tripod_screw_length_mm);
    let into = len - floor;
    let c = kit.printer.clearance_mm;
    out.push(check(
        "tripod_screw_seats",
        depth >= head_h && 2.0 * radius >= head_d + 2.0 * c && into >= MIN_ENGAGEMENT_MM && into <= cam.tripod_max_insertion_mm,
        format!(
            "counterbore {:.2} mm wide and {depth:.2} mm deep for a {head_d} x {head_h} mm head; the {len} mm screw goes {into:.2} mm into the camera (needs {MIN_ENGAGEMENT_MM}-{} mm)",
            2.0 * radius,
            cam.tripod_max_insertion_mm
        ),
    ));
    out.push(saddle_on_crown(kit, &l, &mesh));
    out.push(camera_plug_fits(kit, &l, &mount));
    out
}

/// The pad's thickness may vary this much under the saddle: the foam takes up a quarter of
/// its 1.1 mm (3M's VHB 5952 is made for curved, irregular surfaces).
const PAD_CONFORM_MM: f64 = 0.25;

/// The centre of the crown's sphere (the head's data: `head.crown_top_m`, `crown_radius_mm`) in
/// Pepper's `Head` frame, mm.
fn crown_centre_in_head(kit: &Kit) -> nalgebra::Point3<f64> {
    let [tx, tz] = kit.head.crown_top_m.map(|v| v * 1000.0);
    nalgebra::Point3::new(tx, 0.0, tz - kit.head.crown_radius_mm)
}

/// Both kinds of USB-C plug go into the camera with it on the mount and the mount on the head:
/// each plug's body meets neither the mount nor Pepper's crown (the head's data, not the
/// saddle's design).
fn camera_plug_fits(kit: &Kit, l: &MountLayout, mount: &Manifold) -> FitCheck {
    let c = super::layout::mount_in_head_mm(kit).inverse() * crown_centre_in_head(kit);
    let crown = Manifold::sphere(kit.head.crown_radius_mm, parts::SPHERE_SEGMENTS).translate(c.x, c.y, c.z);
    let blocked: Vec<String> = super::layout::camera_usb_plugs(kit, l)
        .iter()
        .filter_map(|(name, boxes)| {
            let body = parts::union_all(boxes.iter().map(cuboid));
            let (m, head) = (overlap(&body, mount), overlap(&body, &crown));
            (m + head >= TOUCH_MM3).then(|| format!("{name} (mount {m:.0} mm^3, head {head:.0} mm^3)"))
        })
        .collect();
    check(
        "camera_plug_fits",
        blocked.is_empty(),
        if blocked.is_empty() {
            format!(
                "a straight and a right-angle USB-C plug go into the camera {} mm behind its front, clear of the mount and the head",
                kit.camera.usb_c_from_front_mm
            )
        } else {
            format!("blocked USB-C plugs: {}", blocked.join(", "))
        },
    )
}

/// The saddle rests on Pepper's crown (the head's data, not the saddle's design radius): under
/// a grid over the footprint, the gap from the mesh's underside to the crown's sphere equals
/// the pad's thickness within what the foam takes up, and never goes below zero.
fn saddle_on_crown(kit: &Kit, l: &MountLayout, mesh: &TriMesh) -> FitCheck {
    let h = &kit.head;
    let centre = crown_centre_in_head(kit);
    let to_head = super::layout::mount_in_head_mm(kit);
    let f = &l.saddle_footprint;
    let keep_out = kit.mount.tripod_counterbore_diameter_mm / 2.0 + 1.0;
    let pad = kit.mount.pad_thickness_mm;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..=6 {
        for j in 0..=6 {
            let x = f.min[0] + 0.5 + (f.max[0] - f.min[0] - 1.0) * i as f64 / 6.0;
            let y = f.min[1] + 0.5 + (f.max[1] - f.min[1] - 1.0) * j as f64 / 6.0;
            if (x - l.tripod[0]).hypot(y - l.tripod[1]) < keep_out {
                continue;
            }
            let from = f.min[2] - 2.0;
            let z = from + free_run(mesh, |z| [x, y, z], from, 0.5);
            let gap = ((to_head * nalgebra::Point3::new(x, y, z)) - centre).norm() - h.crown_radius_mm;
            lo = lo.min(gap);
            hi = hi.max(gap);
        }
    }
    check(
        "saddle_fits_crown",
        lo >= 0.0 && lo >= pad - PAD_CONFORM_MM && hi <= pad + PAD_CONFORM_MM,
        format!(
            "the saddle stands {lo:.2}-{hi:.2} mm off the {:.0} mm crown (head.crown_radius_mm) for a {pad} mm pad (it takes up +-{PAD_CONFORM_MM} mm)",
            h.crown_radius_mm
        ),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_converter_stacked_on_the_battery_keeps_it_in_the_box() {
        // The layout puts them side by side; put the converter back on top of the battery (as
        // the box once had it) and the battery can no longer come out past it.
        let kit = Kit::builtin();
        let mut l = BoxLayout::new(&kit);
        let box_s = parts::box_solid(&kit);
        assert!(battery_lifts_out(&kit, &l, &box_s).ok);
        let (b, d) = (l.battery, kit.dcdc.size_mm);
        l.dcdc = Aabb::new([b.min[0], b.min[1], b.max[2]], [b.min[0] + d[0], b.min[1] + d[1], b.max[2] + d[2]]);
        let c = battery_lifts_out(&kit, &l, &box_s);
        assert!(!c.ok && c.detail.contains("the converter by"), "{}", c.detail);
    }
}
