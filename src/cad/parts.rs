//! The printable solids, described as [`Csg`] trees from [`super::layout`]: the camera mount,
//! the box and the two lids. `*_solid` functions give the part where it sits in its layout's
//! frame (for fit checks); [`print_csg`] and [`print_solid`] give it in its print orientation
//! (flat face on the bed at z = 0).

use manifold_rs::Manifold;

use super::csg::Csg;
pub use super::csg::{SPHERE_SEGMENTS, cuboid, cyl_z, union_all};
use super::layout::{Aabb, BoxLayout, LidLayout, MountLayout};
use crate::kit::Kit;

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

/// The camera mount in the mount frame.
pub fn camera_mount_csg(kit: &Kit) -> Csg {
    let l = MountLayout::new(kit);
    let m = &kit.mount;
    let bt = m.base_thickness_mm;
    let top = l.upright.max[2];
    let back = l.upright.min[0];
    let tab_end = l.base.min[0];
    let gussets =
        l.gussets.iter().map(|&[y0, y1]| Csg::PrismY { triangle: [[tab_end, bt], [back, bt], [back, top]], y0, y1 });
    // The saddle: the footprint under the base less the crown's sphere (grown by the pad).
    let crown = Csg::Sphere { centre: l.crown_centre, radius: l.crown_radius_with_pad };
    let saddle = Csg::Cuboid(l.saddle_footprint).minus(crown);
    let body = Csg::union([Csg::Cuboid(l.base), Csg::Cuboid(l.upright), saddle].into_iter().chain(gussets));

    let mut cut = Vec::new();
    for [y, z] in l.m3_holes {
        cut.push(Csg::cyl_x(y, z, back - 1.0, 1.0, m.m3_clearance_mm));
        cut.push(Csg::cyl_x(y, z, back - 1.0, back + m.m3_counterbore_depth_mm, m.m3_counterbore_diameter_mm));
    }
    let [tx, ty] = l.tripod;
    // Through the saddle too: the screw goes in from below before the mount is taped on.
    let below = l.saddle_footprint.min[2] - 1.0;
    cut.push(Csg::cyl_z(tx, ty, below, bt + 1.0, m.tripod_clearance_mm));
    cut.push(Csg::cyl_z(tx, ty, below, m.tripod_counterbore_depth_mm, m.tripod_counterbore_diameter_mm));
    body.minus(Csg::Union(cut))
}

/// The box in the box frame.
pub fn box_csg(kit: &Kit) -> Csg {
    let l = BoxLayout::new(kit);
    let b = &kit.box_;
    let raise = |a: &Aabb| Csg::Cuboid(Aabb::new(a.min, [a.max[0], a.max[1], a.max[2] + 1.0]));
    let shell = Csg::union([Csg::Cuboid(l.body), Csg::Cuboid(l.ears[0]), Csg::Cuboid(l.ears[1])])
        .minus(raise(&l.jetson_bay))
        .minus(raise(&l.battery_bay));
    let f = l.jetson_bay.min[2];
    let z1 = l.board.min[2];
    let standoffs =
        Csg::union(l.standoffs.iter().map(|[x, y]| Csg::cyl_z(*x, *y, f - 0.01, z1, b.standoff_diameter_mm)));
    let inserts = Csg::union(
        l.standoffs.iter().map(|[x, y]| Csg::cyl_z(*x, *y, z1 - b.insert_depth_mm, z1 + 1.0, b.insert_hole_mm)),
    );
    // The lids' corner bosses, full height, each with an M3 insert's hole from the top.
    let top = l.body.max[2];
    let lid_screws: Vec<[f64; 2]> = l.lid_jetson.screws.iter().chain(&l.lid_battery.screws).copied().collect();
    let bosses = Csg::union(lid_screws.iter().map(|[x, y]| Csg::cyl_z(*x, *y, f - 0.01, top, b.lid_boss_diameter_mm)));
    let lid_inserts = Csg::union(
        lid_screws
            .iter()
            .map(|[x, y]| Csg::cyl_z(*x, *y, top - b.lid_insert_depth_mm, top + 1.0, b.lid_insert_hole_mm)),
    );
    let cuts = Csg::union(
        l.vent_slots
            .iter()
            .chain([&l.io_opening, &l.cable_exit, &l.switch_cutout])
            .chain(l.strap_slots.iter())
            .map(|a| Csg::Cuboid(*a)),
    );
    Csg::union([shell, standoffs, bosses]).minus(inserts).minus(lid_inserts).minus(cuts)
}

fn lid_csg(kit: &Kit, lid: &LidLayout) -> Csg {
    let (z0, z1) = (lid.lip_outer.min[2] - 1.0, lid.plate.max[2] + 1.0);
    let notches =
        Csg::union(lid.screws.iter().map(|[x, y]| Csg::cyl_z(*x, *y, z0, lid.plate.min[2], lid.boss_keepout_mm)));
    let lip = Csg::Cuboid(lid.lip_outer).minus(Csg::Cuboid(lid.lip_inner)).minus(notches);
    let holes = Csg::union(lid.screws.iter().map(|[x, y]| Csg::cyl_z(*x, *y, z0, z1, kit.lids.screw_clearance_mm)));
    let vents = Csg::union(lid.vent_slots.iter().map(|a| Csg::Cuboid(*a)));
    Csg::union([Csg::Cuboid(lid.plate), lip]).minus(vents).minus(holes)
}

/// A part where it sits in its layout's frame.
pub fn placed_csg(kit: &Kit, part: PartName) -> Csg {
    match part {
        PartName::CameraMount => camera_mount_csg(kit),
        PartName::Box => box_csg(kit),
        PartName::LidJetson => lid_csg(kit, &BoxLayout::new(kit).lid_jetson),
        PartName::LidBattery => lid_csg(kit, &BoxLayout::new(kit).lid_battery),
    }
}

/// A part in its print orientation; lids are turned over so the plate lies on the bed.
pub fn print_csg(kit: &Kit, part: PartName) -> Csg {
    let placed = placed_csg(kit, part);
    let l = BoxLayout::new(kit);
    let flip = |lid: &LidLayout| {
        let p = lid.plate;
        placed.clone().turn_x(180.0, [0.0, p.min[1] + p.max[1], p.max[2]])
    };
    match part {
        // On its side (the flat y = -width/2 face down): the saddle's dome would be a
        // support-filled overhang face down, and the upright's joint with the base lies within
        // each layer instead of across them.
        PartName::CameraMount => placed.turn_x(90.0, [0.0, 0.0, kit.mount.width_mm / 2.0]),
        PartName::Box => placed,
        PartName::LidJetson => flip(&l.lid_jetson),
        PartName::LidBattery => flip(&l.lid_battery),
    }
}

/// The camera mount in the mount frame, as a mesh.
pub fn camera_mount_solid(kit: &Kit) -> Manifold {
    placed_csg(kit, PartName::CameraMount).manifold()
}

/// The box in the box frame, as a mesh.
pub fn box_solid(kit: &Kit) -> Manifold {
    placed_csg(kit, PartName::Box).manifold()
}

/// The Jetson lid, closed on the box (box frame), as a mesh.
pub fn lid_jetson_solid(kit: &Kit) -> Manifold {
    placed_csg(kit, PartName::LidJetson).manifold()
}

/// The battery lid, closed on the box (box frame), as a mesh.
pub fn lid_battery_solid(kit: &Kit) -> Manifold {
    placed_csg(kit, PartName::LidBattery).manifold()
}

/// A part in its print orientation, as a mesh.
pub fn print_solid(kit: &Kit, part: PartName) -> Manifold {
    print_csg(kit, part).manifold()
}
