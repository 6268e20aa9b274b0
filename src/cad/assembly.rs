//! The kit put together, for the docs: the box with the bought parts where the layout puts them
//! (the Jetson board and the plugs in its connectors, the battery, the converter, the switch),
//! as boxes at their real sizes, and the lids lifted off above it (the exploded view) or left
//! off so that the inside shows.

use super::layout::{Aabb, BoxLayout};
use super::mesh::TriMesh;
use super::parts::{self, cuboid};
use super::preview::{Item, PART};
use crate::kit::Kit;

/// Colours of the bought parts.
const BOARD: [f32; 3] = [40.0, 140.0, 70.0];
const PLUG: [f32; 3] = [110.0, 110.0, 120.0];
const BATTERY: [f32; 3] = [50.0, 90.0, 200.0];
const CONVERTER: [f32; 3] = [200.0, 60.0, 50.0];
const SWITCH: [f32; 3] = [60.0, 60.0, 60.0];

/// How far the exploded view lifts each lid and the battery, in box heights.
const LIDS_LIFT: f64 = 1.3;
const BATTERY_LIFT: f64 = 0.55;

/// Which picture.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum View {
    /// Lids off, everything in place and plugged in.
    Open,
    /// The lids and the battery lifted straight up out of the box.
    Exploded,
}

impl View {
    pub const ALL: [View; 2] = [View::Open, View::Exploded];

    /// The picture's file stem in the docs (`assembly.png`, `exploded.png`).
    pub fn as_str(self) -> &'static str {
        match self {
            View::Open => "assembly",
            View::Exploded => "exploded",
        }
    }
}

/// The meshes of the picture and their colours, in the box frame.
pub fn scene(kit: &Kit, view: View) -> Vec<(TriMesh, [f32; 3])> {
    let l = BoxLayout::new(kit);
    let height = l.body.max[2];
    let lift = |a: &Aabb, by: f64| Aabb::new([a.min[0], a.min[1], a.min[2] + by], [a.max[0], a.max[1], a.max[2] + by]);
    let battery_lift = if view == View::Exploded { BATTERY_LIFT * height } else { 0.0 };
    let mesh = |m: &manifold_rs::Manifold| TriMesh::from_manifold(m);
    let mut out = vec![
        (mesh(&parts::box_solid(kit)), PART),
        (mesh(&cuboid(&l.board)), BOARD),
        (mesh(&cuboid(&lift(&l.battery, battery_lift))), BATTERY),
        (mesh(&cuboid(&l.dcdc)), CONVERTER),
        (mesh(&cuboid(&l.switch_body).union(&cuboid(&l.switch_bezel))), SWITCH),
    ];
    out.extend(super::layout::plug_paths(kit, &l.board).iter().map(|p| (mesh(&cuboid(p)), PLUG)));
    if view == View::Exploded {
        let up = LIDS_LIFT * height;
        for lid in [parts::lid_jetson_solid(kit), parts::lid_battery_solid(kit)] {
            out.push((mesh(&lid.translate(0.0, 0.0, up)), PART));
        }
    }
    out
}

/// The picture of [`scene`].
pub fn render(kit: &Kit, view: View, width: u32, height: u32) -> image::RgbImage {
    let meshes = scene(kit, view);
    let items: Vec<Item> = meshes.iter().map(|(mesh, colour)| Item { mesh, colour: *colour }).collect();
    super::preview::render_scene(&items, width, height)
}
