//! Where everything goes, as plain numbers: the box's compartments, the board and the battery
//! inside them, the lids, and the camera mount with the camera on it. The solids
//! ([`super::parts`]) and the fit checks ([`super::fit`]) both read these, so they cannot drift.
//!
//! Box frame: origin at the outer corner of the box body (x along the length, y across,
//! z up from the underside of the floor). Mount frame: origin on the underside of the base,
//! under the camera's back face, at the width centre; x forward (the camera's view), y left, z up.

use crate::kit::{BoardEdge, Kit};

/// An axis-aligned box `[min, max]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl Aabb {
    pub fn new(min: [f64; 3], max: [f64; 3]) -> Self {
        Aabb { min, max }
    }
    pub fn size(&self) -> [f64; 3] {
        [0, 1, 2].map(|i| self.max[i] - self.min[i])
    }
    pub fn centre(&self) -> [f64; 3] {
        [0, 1, 2].map(|i| (self.max[i] + self.min[i]) / 2.0)
    }
}

/// The box, its compartments and what they hold.
#[derive(Clone, Debug, PartialEq)]
pub struct BoxLayout {
    /// Bounding size of the printed box including the strap ears.
    pub outer: [f64; 3],
    /// The box body (walls and floor), without the ears.
    pub body: Aabb,
    pub jetson_bay: Aabb,
    pub battery_bay: Aabb,
    pub partition: Aabb,
    /// The board where it sits on the standoffs.
    pub board: Aabb,
    /// The air wanted above the board.
    pub headroom: Aabb,
    /// Standoff centres `[x, y]` (the design's `box.standoffs_mm` placed with the board).
    pub standoffs: Vec<[f64; 2]>,
    pub battery: Aabb,
    /// The DC-DC converter, on the floor beside the battery: the battery lifts out past it.
    pub dcdc: Aabb,
    /// The two strap ears at the ends.
    pub ears: [Aabb; 2],
    /// The strap slots through the ears.
    pub strap_slots: [Aabb; 2],
    /// Vent slots in the Jetson bay's far end wall.
    pub vent_slots: Vec<Aabb>,
    /// The opening in the outer wall (y = 0) that the board's I/O edge faces.
    pub io_opening: Aabb,
    /// The DC cable's exit through the battery bay's end wall at x = 0, by the converter.
    pub cable_exit: Aabb,
    /// The switch's cut-out through the battery bay's end wall at x = 0, by the battery.
    pub switch_cutout: Aabb,
    /// The switch's body behind that wall, and its bezel on the outside.
    pub switch_body: Aabb,
    pub switch_bezel: Aabb,
    /// The lids' plates and lips, in the box frame (where they sit when closed).
    pub lid_jetson: LidLayout,
    pub lid_battery: LidLayout,
}

/// A lid: a plate on the walls' top and a lip that drops into its compartment.
#[derive(Clone, Debug, PartialEq)]
pub struct LidLayout {
    pub plate: Aabb,
    pub lip_outer: Aabb,
    pub lip_inner: Aabb,
    pub vent_slots: Vec<Aabb>,
    /// The screws `[x, y]` through the plate into the bay's corner bosses.
    pub screws: Vec<[f64; 2]>,
    /// The diameter cleared around each boss in the lip (the boss and the clearance).
    pub boss_keepout_mm: f64,
}

impl BoxLayout {
    pub fn new(kit: &Kit) -> Self {
        let b = &kit.box_;
        let j = &kit.jetson;
        let c = kit.printer.clearance_mm;
        let (w, f, pt) = (b.wall_mm, b.floor_mm, b.partition_mm);
        let jx = j.size_mm[0] + 2.0 * b.jetson_margin_mm;
        let jy = j.size_mm[1] + 2.0 * b.jetson_margin_mm;
        let bat = &kit.battery.size_mm;
        let dc = &kit.dcdc.size_mm;
        let mb = b.battery_margin_mm;
        let boss = b.lid_boss_diameter_mm;
        // The battery bay, along x: the wiring strip, the battery, and a corner boss beyond it;
        // across: the converter by the partition, the battery by the outer wall, side by side
        // on the floor so that the battery lifts out without the converter moving.
        let bx = (b.wiring_strip_mm + mb + bat[0] + mb + boss).max(mb + dc[0] + mb + boss + b.wiring_strip_mm);
        let by = mb + dc[1] + mb + bat[1] + mb;
        let x_in = jx.max(bx);
        let h = (b.standoff_height_mm + j.size_mm[2] + j.heatsink_headroom_mm)
            .max(bat[2].max(dc[2]) + kit.lids.lip_depth_mm + c); // the lids' lips stay above the battery
        let body = Aabb::new([0.0, 0.0, 0.0], [x_in + 2.0 * w, w + jy + pt + by + w, f + h]);
        let top = f + h;
        let jetson_bay = Aabb::new([w, w, f], [w + x_in, w + jy, top]);
        let partition = Aabb::new([w, w + jy, f], [w + x_in, w + jy + pt, top]);
        let battery_bay = Aabb::new([w, w + jy + pt, f], [w + x_in, w + jy + pt + by, top]);

        let bc = jetson_bay.centre();
        let board_z = f + b.standoff_height_mm;
        let board = Aabb::new(
            [bc[0] - j.size_mm[0] / 2.0, bc[1] - j.size_mm[1] / 2.0, board_z],
            [bc[0] + j.size_mm[0] / 2.0, bc[1] + j.size_mm[1] / 2.0, board_z + j.size_mm[2]],
        );
        let headroom = Aabb::new(
            [board.min[0], board.min[1], board.max[2]],
            [board.max[0], board.max[1], board.max[2] + j.heatsink_headroom_mm],
        );
        // The board frame (origin at the DC-jack end of the I/O edge, x along it, y into the
        // board) in the box: the I/O edge faces the outer wall at y = 0, the jack at the port end.
        let standoffs = b.standoffs_mm.iter().map(|&p| board_to_box(&board, p)).collect();

        // The battery after the wiring strip (at the port end, x = 0) by the outer wall; the
        // converter towards the far end by the partition, each clear of the corner bosses.
        let bat_min = [w + b.wiring_strip_mm + mb, battery_bay.max[1] - mb - bat[1], f];
        let battery = Aabb::new(bat_min, [bat_min[0] + bat[0], bat_min[1] + bat[1], f + bat[2]]);
        let dc_min = [w + x_in - boss - mb - dc[0], battery_bay.min[1] + mb, f];
        let dcdc = Aabb::new(dc_min, [dc_min[0] + dc[0], dc_min[1] + dc[1], f + dc[2]]);

        // Strap ears at both ends, level with the floor.
        let [slot_len, slot_w] = b.strap_slot_mm;
        let ear_x = slot_w + 2.0 * EAR_RIM_WALLS * w;
        let ear_y = slot_len + 2.0 * EAR_RIM_WALLS * w;
        let ear_t = EAR_THICKNESS_FLOORS * f;
        let yc = body.max[1] / 2.0;
        let ear = |x0: f64| Aabb::new([x0, yc - ear_y / 2.0, 0.0], [x0 + ear_x, yc + ear_y / 2.0, ear_t]);
        let ears = [ear(-ear_x), ear(body.max[0])];
        let slot = |e: &Aabb| {
            let c = e.centre();
            Aabb::new(
                [c[0] - slot_w / 2.0, c[1] - slot_len / 2.0, -1.0],
                [c[0] + slot_w / 2.0, c[1] + slot_len / 2.0, ear_t + 1.0],
            )
        };
        let strap_slots = [slot(&ears[0]), slot(&ears[1])];
        let outer = [body.max[0] + 2.0 * ear_x, body.max[1], body.max[2]];

        // Vent slots in the Jetson bay's far end wall (x = max), level with the heatsink.
        let n = b.vent_slot_count.max(1) as f64;
        let span = END_VENT_SPAN * jy;
        let pitch = span / n;
        let vz0 = board.min[2] + END_VENT_ABOVE_BOARD_MM;
        let vz1 = top - END_VENT_BELOW_RIM_MM;
        let vent_slots = (0..b.vent_slot_count)
            .map(|i| {
                let yc = jetson_bay.centre()[1] - span / 2.0 + pitch * (i as f64 + 0.5);
                let half = b.vent_slot_width_mm / 2.0;
                Aabb::new([body.max[0] - w - 1.0, yc - half, vz0], [body.max[0] + 1.0, yc + half, vz1])
            })
            .collect();

        // The I/O opening: every I/O-edge plug's outline with a margin, through the outer wall.
        let plugs = plug_paths(kit, &board);
        let io: Vec<&Aabb> =
            plugs.iter().zip(&j.connectors).filter(|(_, c)| c.edge == BoardEdge::Io).map(|(p, _)| p).collect();
        let mg = b.io_opening_margin_mm;
        let io_opening = if io.is_empty() {
            Aabb::new([0.0; 3], [0.0; 3])
        } else {
            let lo = |i: usize| io.iter().map(|p| p.min[i]).fold(f64::INFINITY, f64::min) - mg;
            let hi = |i: usize| io.iter().map(|p| p.max[i]).fold(f64::NEG_INFINITY, f64::max) + mg;
            Aabb::new([lo(0), -1.0, lo(2)], [hi(0), w + 1.0, hi(2).min(top + 1.0)])
        };

        // Both through the battery bay's end wall at x = 0: the DC cable by the converter, low;
        // the switch by the battery, halfway up (`power.switch_*`, the maker's drawing).
        let d = b.cable_hole_diameter_mm;
        let cy = dcdc.centre()[1];
        let (z0, z1) = (f + CABLE_EXIT_ABOVE_FLOOR_MM, f + CABLE_EXIT_ABOVE_FLOOR_MM + d);
        let cable_exit = Aabb::new([-1.0, cy - d / 2.0, z0], [w + 1.0, cy + d / 2.0, z1]);
        let p = &kit.power;
        let (sy, sz) = (battery.centre()[1], (f + top) / 2.0);
        let around = |[wy, wz]: [f64; 2], x0: f64, x1: f64| {
            Aabb::new([x0, sy - wy / 2.0, sz - wz / 2.0], [x1, sy + wy / 2.0, sz + wz / 2.0])
        };
        let switch_cutout = around(p.switch_cutout_mm, -1.0, w + 1.0);
        let switch_body = around(p.switch_cutout_mm, w, w + p.switch_depth_mm);
        let switch_bezel = around(p.switch_bezel_mm, -BEZEL_HEIGHT_MM, 0.0);

        let l = &kit.lids;
        let keepout = boss + 2.0 * c;
        let lid = |bay: &Aabb, y0: f64, y1: f64, vents: u32, over: &Aabb| {
            let plate = Aabb::new([0.0, y0, top], [body.max[0], y1, top + l.thickness_mm]);
            let lip_outer = Aabb::new(
                [bay.min[0] + c, bay.min[1] + c, top - l.lip_depth_mm],
                [bay.max[0] - c, bay.max[1] - c, top],
            );
            let lw = l.lip_wall_mm;
            let lip_inner = Aabb::new(
                [lip_outer.min[0] + lw, lip_outer.min[1] + lw, top - l.lip_depth_mm - 1.0],
                [lip_outer.max[0] - lw, lip_outer.max[1] - lw, top],
            );
            // Slots across what they cool (`over`), within the lip and clear of the bosses.
            let (x0, x1) = (over.min[0].max(lip_inner.min[0] + keepout), over.max[0].min(lip_inner.max[0] - keepout));
            let (sy0, sy1) =
                (over.min[1].max(lip_inner.min[1]) + VENT_END_MM, over.max[1].min(lip_inner.max[1]) - VENT_END_MM);
            let pitch = (x1 - x0) / vents.max(1) as f64;
            let vent_slots = (0..vents)
                .map(|i| {
                    let xc = x0 + pitch * (i as f64 + 0.5);
                    Aabb::new(
                        [xc - l.vent_slot_width_mm / 2.0, sy0, top - 1.0],
                        [xc + l.vent_slot_width_mm / 2.0, sy1, top + l.thickness_mm + 1.0],
                    )
                })
                .collect();
            LidLayout {
                plate,
                lip_outer,
                lip_inner,
                vent_slots,
                screws: corner_bosses(bay, boss),
                boss_keepout_mm: keepout,
            }
        };
        let mid = partition.centre()[1];
        let lid_jetson = lid(&jetson_bay, 0.0, mid - c / 2.0, l.vent_slot_count, &board);
        let lid_battery = lid(&battery_bay, mid + c / 2.0, body.max[1], l.battery_vent_slot_count, &dcdc);

        BoxLayout {
            outer,
            body,
            jetson_bay,
            battery_bay,
            partition,
            board,
            headroom,
            standoffs,
            battery,
            dcdc,
            ears,
            strap_slots,
            vent_slots,
            io_opening,
            cable_exit,
            switch_cutout,
            switch_body,
            switch_bezel,
            lid_jetson,
            lid_battery,
        }
    }
}

/// Each strap ear keeps this many wall thicknesses of rim on every side of its slot, and is
/// this many floor thicknesses thick: it carries the robot's strap.
const EAR_RIM_WALLS: f64 = 2.0;
const EAR_THICKNESS_FLOORS: f64 = 2.0;
/// The end wall's vents span this share of the bay's width (its ends keep the corners stiff),
/// from this far above the board to this far below the rim (the lid's lip).
const END_VENT_SPAN: f64 = 0.7;
const END_VENT_ABOVE_BOARD_MM: f64 = 2.0;
const END_VENT_BELOW_RIM_MM: f64 = 4.0;
/// The cable exit's bottom this far above the floor, so that the hole's lower edge bridges
/// over a solid base.
const CABLE_EXIT_ABOVE_FLOOR_MM: f64 = 2.0;
/// How far the switch's bezel stands out of the wall (for the fit check's probe), mm.
const BEZEL_HEIGHT_MM: f64 = 3.0;
/// Vent slots stop this far short of the ends of what they cool, mm (the plate keeps a rim).
const VENT_END_MM: f64 = 2.0;
/// Each corner boss reaches this far into the two walls it stands against, so that the union
/// is one solid rather than two touching along a line, mm.
const BOSS_INTO_WALL_MM: f64 = 1.0;

/// The centres of the four corner bosses of a bay, `diameter` wide.
pub fn corner_bosses(bay: &Aabb, diameter: f64) -> Vec<[f64; 2]> {
    let i = diameter / 2.0 - BOSS_INTO_WALL_MM;
    let (x0, x1, y0, y1) = (bay.min[0] + i, bay.max[0] - i, bay.min[1] + i, bay.max[1] - i);
    vec![[x0, y0], [x1, y0], [x0, y1], [x1, y1]]
}

/// A board-frame point (origin at the DC-jack end of the I/O edge, x along it, y into the
/// board) in the box frame.
pub fn board_to_box(board: &Aabb, [x, y]: [f64; 2]) -> [f64; 2] {
    [board.min[0] + x, board.min[1] + y]
}

/// Each connector's plug body in the box frame, from the board's edge outwards by the plug's
/// depth, centred on the connector's height above the board's top face.
pub fn plug_paths(kit: &Kit, board: &Aabb) -> Vec<Aabb> {
    let j = &kit.jetson;
    let pcb_top = board.min[2] + j.pcb_thickness_mm;
    j.connectors
        .iter()
        .map(|c| {
            let [w, h, depth] = c.plug_mm;
            let x = board.min[0] + c.along_mm;
            let zc = pcb_top + c.top_mm / 2.0;
            let (y0, y1) = match c.edge {
                BoardEdge::Io => (board.min[1] - depth, board.min[1]),
                BoardEdge::Far => (board.max[1], board.max[1] + depth),
            };
            Aabb::new([x - w / 2.0, y0, zc - h / 2.0], [x + w / 2.0, y1, zc + h / 2.0])
        })
        .collect()
}

/// The camera mount and the camera on it, in the mount frame.
#[derive(Clone, Debug, PartialEq)]
pub struct MountLayout {
    /// The base plate (the tab behind the upright plus the shelf under the camera).
    pub base: Aabb,
    /// The upright plate the camera's back is screwed to.
    pub upright: Aabb,
    /// The camera body.
    pub camera: Aabb,
    /// Rear M3 hole centres `[y, z]` (axes along x through the upright).
    pub m3_holes: [[f64; 2]; 2],
    /// The 1/4-20 thread of the camera `[x, y]` (axis along z through the base).
    pub tripod: [f64; 2],
    /// The saddle under the base: the base's footprint from `saddle_bottom_z` up to the base,
    /// less the crown (a sphere) grown by the adhesive pad.
    pub saddle_footprint: Aabb,
    /// The crown's sphere in the mount frame: centre (mm) and radius grown by the pad (mm).
    pub crown_centre: [f64; 3],
    pub crown_radius_with_pad: f64,
    /// Side gussets between the tab and the upright: `(y_min, y_max)` each.
    pub gussets: [[f64; 2]; 2],
}

impl MountLayout {
    pub fn new(kit: &Kit) -> Self {
        let m = &kit.mount;
        let cam = &kit.camera;
        let (bt, ut) = (m.base_thickness_mm, m.upright_thickness_mm);
        let [cd, _cw, ch] = cam.size_mm;
        let hw = m.width_mm / 2.0;
        let base = Aabb::new([-(ut + m.tab_length_mm), -hw, 0.0], [cd, hw, bt]);
        let upright = Aabb::new([-ut, -hw, 0.0], [0.0, hw, bt + ch]);
        let camera = Aabb::new([0.0, -cam.size_mm[1] / 2.0, bt], [cd, cam.size_mm[1] / 2.0, bt + ch]);
        // The mount's own design values: the fit checks hold them against the camera's data.
        let s = m.camera_screw_spacing_mm / 2.0;
        let hz = bt + m.camera_screw_height_mm;
        let g = m.base_thickness_mm / 2.0;
        // The saddle: the design's sphere (saddle_radius_mm) seen from the mount frame.
        let head = mount_in_head_mm(kit);
        let r = m.saddle_radius_mm + m.pad_thickness_mm;
        let top = kit.head.crown_top_m.map(|v| v * 1000.0);
        let centre = head.inverse() * nalgebra::Point3::new(top[0], 0.0, top[1] - m.saddle_radius_mm);
        // Lowest point of the sphere's upper cap under the base's footprint (its corners).
        let lowest = [base.min[0], base.max[0]]
            .into_iter()
            .flat_map(|x| [-hw, hw].map(|y| (x, y)))
            .map(|(x, y)| {
                let h2 = r * r - (x - centre.x).powi(2) - (y - centre.y).powi(2);
                centre.z + h2.max(0.0).sqrt()
            })
            .fold(f64::INFINITY, f64::min);
        let saddle_footprint = Aabb::new([base.min[0], -hw, lowest - 1.0], [base.max[0], hw, 0.01]);
        MountLayout {
            base,
            upright,
            camera,
            m3_holes: [[-s, hz], [s, hz]],
            tripod: [cd - m.tripod_hole_from_front_mm, 0.0],
            saddle_footprint,
            crown_centre: [centre.x, centre.y, centre.z],
            crown_radius_with_pad: r,
            gussets: [[-hw, -hw + g], [hw - g, hw]],
        }
    }
}

/// The camera's USB-C plugs where they sit when plugged in, in the mount frame: a straight plug
/// out of the -y end face, and a right-angle plug (out, then its body running back along -x).
pub fn camera_usb_plugs(kit: &Kit, l: &MountLayout) -> [(&'static str, Vec<Aabb>); 2] {
    let cam = &kit.camera;
    let x = l.camera.max[0] - cam.usb_c_from_front_mm;
    let (y, z) = (l.camera.min[1], (l.camera.min[2] + l.camera.max[2]) / 2.0);
    let [w, h, len] = cam.usb_plug_mm;
    let straight = Aabb::new([x - w / 2.0, y - len, z - h / 2.0], [x + w / 2.0, y, z + h / 2.0]);
    let [rw, rh, rlen] = cam.usb_right_angle_plug_mm;
    let out = cam.usb_right_angle_out_mm;
    let head = Aabb::new([x - rw / 2.0, y - out, z - rh / 2.0], [x + rw / 2.0, y, z + rh / 2.0]);
    let body = Aabb::new([x + rw / 2.0 - rlen, y - out, z - rh / 2.0], [x - rw / 2.0, y - out + rw, z + rh / 2.0]);
    [("straight", vec![straight]), ("right-angle, cable back", vec![head, body])]
}

/// The mount frame in Pepper's `Head` frame, in millimetres: the base's middle sits
/// `saddle_min_thickness_mm + pad_thickness_mm` over the crown's top (`head.crown_top_m`),
/// pitched down by `tilt_deg` about y.
pub fn mount_in_head_mm(kit: &Kit) -> nalgebra::Isometry3<f64> {
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
    let m = &kit.mount;
    let mid = (m.tab_length_mm + m.upright_thickness_mm + kit.camera.size_mm[0]) / 2.0
        - (m.tab_length_mm + m.upright_thickness_mm);
    let [x, z] = kit.head.crown_top_m.map(|v| v * 1000.0);
    let lift = Translation3::new(x, 0.0, z + m.saddle_min_thickness_mm + m.pad_thickness_mm);
    let tilt = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), m.tilt_deg.to_radians());
    Isometry3::from_parts(lift, tilt) * Isometry3::translation(-mid, 0.0, 0.0)
}

/// The nominal pose of `camera_link` in Pepper's `Head` frame (metres): the mount on the
/// crown ([`mount_in_head_mm`]) composed with [`camera_pose`]. What `calibrate` holds a
/// measured pose against.
pub fn camera_in_head(kit: &Kit) -> nalgebra::Isometry3<f64> {
    let mm = mount_in_head_mm(kit);
    let mount = nalgebra::Isometry3::from_parts((mm.translation.vector / 1000.0).into(), mm.rotation);
    mount * camera_pose(kit).isometry()
}

/// The nominal pose of the camera's `camera_link` relative to the mount frame.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct CameraPose {
    /// Translation in metres.
    pub translation_m: [f64; 3],
    /// Rotation as roll, pitch, yaw in radians (x forward, y left, z up).
    pub rpy_rad: [f64; 3],
}

impl CameraPose {
    /// The pose as a rigid transform (metres).
    pub fn isometry(&self) -> nalgebra::Isometry3<f64> {
        let [r, p, y] = self.rpy_rad;
        nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::from(self.translation_m),
            nalgebra::UnitQuaternion::from_euler_angles(r, p, y),
        )
    }
}

/// Where `camera_link` is, nominally, when the camera is screwed to the mount: the camera's
/// tripod thread on the mount's shelf plus Intel's offset from the thread to `camera_link`.
/// The mount holds the camera level and facing +x, so the rotation is the identity.
pub fn camera_pose(kit: &Kit) -> CameraPose {
    let m = MountLayout::new(kit);
    let off = kit.camera.camera_link_from_tripod_mm;
    let t = [m.tripod[0] + off[0], m.tripod[1] + off[1], m.camera.min[2] + off[2]];
    CameraPose { translation_m: t.map(|v| v / 1000.0), rpy_rad: [0.0, 0.0, 0.0] }
}
