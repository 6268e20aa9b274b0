//! The printable solids, built with manifold-rs booleans from [`super::layout`]: the camera
//! mount, the box and the two lids. `*_solid` functions give the part where it sits in its
//! layout's frame (for fit checks); [`print_solid`] gives it in its print orientation
//! (flat face on the bed at z = 0).

use manifold_rs::Manifold;

use super::layout::{Aabb, BoxLayout, LidLayout, MountLayout};
use crate::kit::Kit;

/// Facets on a full circle.
const SEGMENTS: u32 = 48;
/// Segments around the crown's sphere: its facets stay within 0.02 mm of a 105 mm sphere.
pub const SPHERE_SEGMENTS: u32 = 160;

/// The printed parts, in build order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PartName {
    CameraMount,
    Box,
    LidJetson,
    LidBattery,
}

impl PartName {
    pub const ALL: [PartName; 4] = [PartName::CameraMount, PartName::Box, PartName::LidJetson, PartName::LidBattery];

    /// The file stem and the name used everywhere (`camera_mount`, ...).
    pub fn as_str(self) -> &'static str {
        match self {
            PartName::CameraMount => "camera_mount",
            PartName::Box => "box",
            PartName::LidJetson => "lid_jetson",
            PartName::LidBattery => "lid_battery",
        }
    }

    /// Where the part is carried on the robot.
    pub fn location(self) -> crate::kit::Location {
        match self {
            PartName::CameraMount => crate::kit::Location::Head,
            PartName::Box | PartName::LidJetson | PartName::LidBattery => crate::kit::Location::Back,
        }
    }

    pub fn from_stem(stem: &str) -> Option<PartName> {
        PartName::ALL.into_iter().find(|p| p.as_str() == stem)
    }
}

/// A solid cuboid filling `b`.
pub fn cuboid(b: &Aabb) -> Manifold {
    let s = b.size();
    Manifold::cube(s[0], s[1], s[2]).translate(b.min[0], b.min[1], b.min[2])
}

/// A cylinder of diameter `d` along z from `z0` to `z1`, centred on `(x, y)`.
pub fn cyl_z(x: f64, y: f64, z0: f64, z1: f64, d: f64) -> Manifold {
    Manifold::cylinder(d / 2.0, d / 2.0, z1 - z0, SEGMENTS).translate(x, y, z0)
}

/// A cylinder of diameter `d` along x from `x0` to `x1`, centred on `(y, z)`.
pub fn cyl_x(y: f64, z: f64, x0: f64, x1: f64, d: f64) -> Manifold {
    Manifold::cylinder(d / 2.0, d / 2.0, x1 - x0, SEGMENTS).rotate(0.0, 90.0, 0.0).translate(x0, y, z)
}

pub fn union_all(parts: impl IntoIterator<Item = Manifold>) -> Manifold {
    parts.into_iter().fold(Manifold::empty(), |acc, p| acc.union(&p))
}

/// The camera mount in the mount frame.
pub fn camera_mount_solid(kit: &Kit) -> Manifold {
    let l = MountLayout::new(kit);
    let m = &kit.mount;
    let bt = m.base_thickness_mm;
    let top = l.upright.max[2];
    let back = l.upright.min[0];
    let tab_end = l.base.min[0];
    let gussets = l.gussets.iter().map(|&[y0, y1]| {
        let tri: [f64; 6] = [tab_end, bt, back, bt, back, top];
        let poly: &[f64] = &tri;
        // Triangle in the x-z plane: extrude along z, turn z into -y, move to [y0, y1].
        Manifold::extrude(&[poly], y1 - y0, 0, 0.0, 1.0, 1.0).rotate(90.0, 0.0, 0.0).translate(0.0, y1, 0.0)
    });
    // The saddle: the footprint under the base less the crown's sphere (grown by the pad).
    let [cx, cy, cz] = l.crown_centre;
    let crown = Manifold::sphere(l.crown_radius_with_pad, SPHERE_SEGMENTS).translate(cx, cy, cz);
    let saddle = cuboid(&l.saddle_footprint).difference(&crown);
    let body = union_all([cuboid(&l.base), cuboid(&l.upright), saddle].into_iter().chain(gussets));

    let mut cut = Vec::new();
    for [y, z] in l.m3_holes {
        cut.push(cyl_x(y, z, back - 1.0, 1.0, m.m3_clearance_mm));
        cut.push(cyl_x(y, z, back - 1.0, back + m.m3_counterbore_depth_mm, m.m3_counterbore_diameter_mm));
    }
    let [tx, ty] = l.tripod;
    // Through the saddle too: the screw goes in from below before the mount is taped on.
    let below = l.saddle_footprint.min[2] - 1.0;
    cut.push(cyl_z(tx, ty, below, bt + 1.0, m.tripod_clearance_mm));
    cut.push(cyl_z(tx, ty, below, m.tripod_counterbore_depth_mm, m.tripod_counterbore_diameter_mm));
    body.difference(&union_all(cut))
}

/// The box in the box frame.
pub fn box_solid(kit: &Kit) -> Manifold {
    let l = BoxLayout::new(kit);
    let b = &kit.box_;
    let raise = |a: &Aabb| Aabb::new(a.min, [a.max[0], a.max[1], a.max[2] + 1.0]);
    let shell = union_all([cuboid(&l.body), cuboid(&l.ears[0]), cuboid(&l.ears[1])])
        .difference(&cuboid(&raise(&l.jetson_bay)))
        .difference(&cuboid(&raise(&l.battery_bay)));
    let f = l.jetson_bay.min[2];
    let z1 = l.board.min[2];
    let standoffs = union_all(l.standoffs.iter().map(|[x, y]| cyl_z(*x, *y, f - 0.01, z1, b.standoff_diameter_mm)));
    let inserts =
        union_all(l.standoffs.iter().map(|[x, y]| cyl_z(*x, *y, z1 - b.insert_depth_mm, z1 + 1.0, b.insert_hole_mm)));
    // The lids' corner bosses, full height, each with an M3 insert's hole from the top.
    let top = l.body.max[2];
    let lid_screws: Vec<[f64; 2]> = l.lid_jetson.screws.iter().chain(&l.lid_battery.screws).copied().collect();
    let bosses = union_all(lid_screws.iter().map(|[x, y]| cyl_z(*x, *y, f - 0.01, top, b.lid_boss_diameter_mm)));
    let lid_inserts = union_all(
        lid_screws.iter().map(|[x, y]| cyl_z(*x, *y, top - b.lid_insert_depth_mm, top + 1.0, b.lid_insert_hole_mm)),
    );
    let cuts = union_all(
        l.vent_slots
            .iter()
            .chain([&l.io_opening, &l.cable_exit, &l.switch_cutout])
            .chain(l.strap_slots.iter())
            .map(cuboid),
    );
    shell.union(&standoffs).union(&bosses).difference(&inserts).difference(&lid_inserts).difference(&cuts)
}

fn lid_solid(kit: &Kit, lid: &LidLayout) -> Manifold {
    let (z0, z1) = (lid.lip_outer.min[2] - 1.0, lid.plate.max[2] + 1.0);
    let notches = union_all(lid.screws.iter().map(|[x, y]| cyl_z(*x, *y, z0, lid.plate.min[2], lid.boss_keepout_mm)));
    let lip = cuboid(&lid.lip_outer).difference(&cuboid(&lid.lip_inner)).difference(&notches);
    let holes = union_all(lid.screws.iter().map(|[x, y]| cyl_z(*x, *y, z0, z1, kit.lids.screw_clearance_mm)));
    let vents = union_all(lid.vent_slots.iter().map(cuboid));
    cuboid(&lid.plate).union(&lip).difference(&vents).difference(&holes)
}

/// The Jetson lid, closed on the box (box frame).
pub fn lid_jetson_solid(kit: &Kit) -> Manifold {
    lid_solid(kit, &BoxLayout::new(kit).lid_jetson)
}

/// The battery lid, closed on the box (box frame).
pub fn lid_battery_solid(kit: &Kit) -> Manifold {
    lid_solid(kit, &BoxLayout::new(kit).lid_battery)
}

/// A part where it sits in its layout's frame.
pub fn placed_solid(kit: &Kit, part: PartName) -> Manifold {
    match part {
        PartName::CameraMount => camera_mount_solid(kit),
        PartName::Box => box_solid(kit),
        PartName::LidJetson => lid_jetson_solid(kit),
        PartName::LidBattery => lid_battery_solid(kit),
    }
}

/// A part in its print orientation; lids are turned over so the plate lies on the bed.
pub fn print_solid(kit: &Kit, part: PartName) -> Manifold {
    let placed = placed_solid(kit, part);
    let l = BoxLayout::new(kit);
    let flip = |lid: &LidLayout| {
        let p = lid.plate;
        placed.rotate(180.0, 0.0, 0.0).translate(0.0, p.min[1] + p.max[1], p.max[2])
    };
    match part {
        // On its side (the flat y = -width/2 face down): the saddle's dome would be a
        // support-filled overhang face down, and the upright's joint with the base lies within
        // each layer instead of across them.
        PartName::CameraMount => placed.rotate(90.0, 0.0, 0.0).translate(0.0, 0.0, kit.mount.width_mm / 2.0),
        PartName::Box => placed,
        PartName::LidJetson => flip(&l.lid_jetson),
        PartName::LidBattery => flip(&l.lid_battery),
    }
}
