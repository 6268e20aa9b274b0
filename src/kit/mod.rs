//! The kit description (`kit.toml`): every bought component with its size, mounting holes,
//! mass, power, price, supplier and part number; the printer; the parameters of the printed
//! parts; the battery, the DC-DC converter and the battery circuit ([`power`]); the Jetson's
//! power modes.
//!
//! The default kit ([`DEFAULT_KIT_TOML`], the file `bom/kit.toml`) is compiled in, so every
//! command works without a file; `--kit FILE`, else `./kit.toml`, replaces it. Every key is
//! required and unknown keys are refused; [`Kit::parse`] names the key path of any problem
//! (`printer.nozzle_mm: ...`). Tables whose values are not all sourced in the project's
//! hardware facts carry `estimate = true`.

pub mod power;
mod validate;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
pub use power::Power;

/// The default kit description, `bom/kit.toml`.
pub const DEFAULT_KIT_TOML: &str = include_str!("../../bom/kit.toml");

/// The name of the kit file looked for in the current folder.
pub const LOCAL_KIT_FILE: &str = "kit.toml";

/// Printer and filament.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Printer {
    pub estimate: bool,
    pub source: String,
    pub nozzle_mm: f64,
    pub layer_height_mm: f64,
    /// Gap between parts that fit into each other.
    pub clearance_mm: f64,
    /// Thinnest wall any printed part may have.
    pub min_wall_mm: f64,
    /// Build volume `[x, y, z]`.
    pub bed_mm: [f64; 3],
    pub filament: String,
    pub filament_diameter_mm: f64,
    pub filament_density_g_cm3: f64,
    pub filament_price_eur_per_kg: f64,
    pub infill_percent: u32,
    pub perimeters: u32,
    /// Brim around each part's first layer (PETG corners lift), 0 for none.
    pub brim_mm: f64,
}

/// One Jetson power mode and the average draw at the kit's DC input in it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PowerMode {
    pub name: String,
    pub power_w: f64,
}

/// The Jetson developer kit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Jetson {
    pub estimate: bool,
    pub source: String,
    pub name: String,
    pub supplier: String,
    pub part_number: String,
    pub price_eur: f64,
    pub mass_g: f64,
    /// Board `[length x, width y, height z]`.
    pub size_mm: [f64; 3],
    /// Mounting-hole centres `[x, y]` in the board frame: origin at the DC-jack end of the I/O
    /// edge, x along that edge, y into the board (NVIDIA's carrier drawing).
    pub holes_mm: Vec<[f64; 2]>,
    pub hole_diameter_mm: f64,
    pub pcb_thickness_mm: f64,
    /// How far parts (SSD, Wi-Fi card) reach below the board.
    pub below_board_mm: f64,
    /// The plugs along the board's edges.
    pub connectors: Vec<Connector>,
    /// Free air wanted above the board.
    pub heatsink_headroom_mm: f64,
    /// Worst-case draw of the carrier board, SSD, Wi-Fi card and fan beyond a mode's average.
    pub extras_worst_w: f64,
    /// The power mode the kit runs in.
    pub configured_mode: String,
    pub power_modes: Vec<PowerMode>,
}

/// A connector on the board and the plug that goes into it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Connector {
    pub name: String,
    /// The board edge it faces: `io` (y = 0 in the board frame) or `far` (y = the board's width).
    pub edge: BoardEdge,
    /// Its centre along that edge, from the board frame's origin (the DC-jack end).
    pub along_mm: f64,
    /// Its top above the board's top face.
    pub top_mm: f64,
    /// The plug's body beyond the connector: `[width, height, depth]`.
    pub plug_mm: [f64; 3],
    pub estimate: bool,
}

/// A long edge of the board.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoardEdge {
    Io,
    Far,
}

/// The RealSense camera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    pub estimate: bool,
    pub source: String,
    pub name: String,
    pub supplier: String,
    pub part_number: String,
    pub price_eur: f64,
    pub mass_g: f64,
    /// `[depth x (forward), width y, height z]`.
    pub size_mm: [f64; 3],
    pub rear_hole_spacing_mm: f64,
    /// Height of the rear M3 holes above the camera's bottom face.
    pub rear_hole_height_mm: f64,
    pub rear_hole_max_insertion_mm: f64,
    /// How deep a screw may go into the 1/4-20 thread.
    pub tripod_max_insertion_mm: f64,
    /// Distance of the 1/4-20 thread behind the front face.
    pub tripod_from_front_mm: f64,
    /// `camera_link` relative to the tripod thread (x forward, y left, z up).
    pub camera_link_from_tripod_mm: [f64; 3],
    /// The USB-C receptacle on the -y end face, mid-height: its centre behind the front face.
    pub usb_c_from_front_mm: f64,
    /// The plugs a technician may use, `[width along x, height along z, length]`: a straight
    /// one out along -y, and a right-angle one whose body runs `length` back along -x after
    /// `usb_right_angle_out_mm` out of the face.
    pub usb_plug_mm: [f64; 3],
    pub usb_right_angle_plug_mm: [f64; 3],
    pub usb_right_angle_out_mm: f64,
    pub power_w_typical: f64,
    pub power_w_peak: f64,
}

/// The external LiPo battery.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Battery {
    pub estimate: bool,
    pub source: String,
    pub name: String,
    pub supplier: String,
    pub part_number: String,
    pub price_eur: f64,
    pub mass_g: f64,
    pub cells: u32,
    pub capacity_mah: f64,
    pub cell_nominal_v: f64,
    pub cell_min_v: f64,
    pub cell_max_v: f64,
    /// Fraction of the capacity that may be used (0..1].
    pub usable_dod: f64,
    /// Fraction of the labelled capacity the worst pack still delivers (0..1].
    pub capacity_worst_fraction: f64,
    /// Pack `[x, y, z]`.
    pub size_mm: [f64; 3],
    /// The heights `[lowest, highest]` of the packs sold as this one: the lid's foam pad must
    /// hold any of them.
    pub height_range_mm: [f64; 2],
}

impl Battery {
    /// Nominal pack voltage.
    pub fn nominal_v(&self) -> f64 {
        f64::from(self.cells) * self.cell_nominal_v
    }
    /// Minimum pack voltage.
    pub fn min_v(&self) -> f64 {
        f64::from(self.cells) * self.cell_min_v
    }
    /// Full pack voltage.
    pub fn max_v(&self) -> f64 {
        f64::from(self.cells) * self.cell_max_v
    }
}

/// The DC-DC converter between the battery and the Jetson.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DcDc {
    pub estimate: bool,
    pub source: String,
    pub name: String,
    pub supplier: String,
    pub part_number: String,
    pub price_eur: f64,
    pub mass_g: f64,
    /// Output power / input power (0..1], typical.
    pub efficiency: f64,
    /// The lowest efficiency over the pack's voltage range and the load (0..1].
    pub efficiency_worst: f64,
    /// The input range `[min, max]` it regulates over.
    pub input_v: [f64; 2],
    pub output_v: f64,
    pub size_mm: [f64; 3],
}

/// The camera mount's parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountParams {
    pub estimate: bool,
    pub source: String,
    pub base_thickness_mm: f64,
    pub upright_thickness_mm: f64,
    pub tab_length_mm: f64,
    pub width_mm: f64,
    /// How far the camera looks down at people (about the mount's y axis): the base is a
    /// wedge under the shelf, and the nominal pose follows it.
    pub tilt_deg: f64,
    /// The radius of the saddle under the base: the design's answer to `head.crown_radius_mm`.
    pub saddle_radius_mm: f64,
    /// The saddle's thickness under the base's middle, over the crown's top.
    pub saddle_min_thickness_mm: f64,
    /// The adhesive pad between saddle and shell (the BOM's foam tape): no screws, no drilling.
    pub pad_thickness_mm: f64,
    pub m3_clearance_mm: f64,
    pub m3_counterbore_diameter_mm: f64,
    pub m3_counterbore_depth_mm: f64,
    /// The mount's M3 holes, centre to centre: the design's answer to `camera.rear_hole_spacing_mm`.
    pub camera_screw_spacing_mm: f64,
    /// Their height above the shelf (for `camera.rear_hole_height_mm`).
    pub camera_screw_height_mm: f64,
    /// The 1/4-20 hole behind the camera's front face (for `camera.tripod_from_front_mm`).
    pub tripod_hole_from_front_mm: f64,
    pub tripod_clearance_mm: f64,
    pub tripod_counterbore_diameter_mm: f64,
    pub tripod_counterbore_depth_mm: f64,
    /// The bought 1/4-20 screw: head diameter and height, and length under the head.
    pub tripod_screw_head_diameter_mm: f64,
    pub tripod_screw_head_height_mm: f64,
    pub tripod_screw_length_mm: f64,
}

/// The box's parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxParams {
    pub estimate: bool,
    pub source: String,
    pub wall_mm: f64,
    pub floor_mm: f64,
    pub partition_mm: f64,
    pub jetson_margin_mm: f64,
    pub battery_margin_mm: f64,
    /// The battery bay's port end, before the battery: room for the switch's body behind the
    /// end wall, the fuse, the alarm and the cable exit.
    pub wiring_strip_mm: f64,
    pub standoff_height_mm: f64,
    pub standoff_diameter_mm: f64,
    /// The standoffs in the board frame: the design's answer to `jetson.holes_mm`.
    pub standoffs_mm: Vec<[f64; 2]>,
    /// The heat-set inserts' hole in the standoffs: diameter and depth (the BOM's insert).
    pub insert_hole_mm: f64,
    pub insert_depth_mm: f64,
    pub vent_slot_width_mm: f64,
    pub vent_slot_count: u32,
    /// The DC cable's exit through the battery bay's end wall (to the jack on the I/O edge).
    pub cable_hole_diameter_mm: f64,
    /// Room around the plugs in the I/O opening of the outer wall.
    pub io_opening_margin_mm: f64,
    /// `[length, width]` of each of the two strap slots in the floor.
    pub strap_slot_mm: [f64; 2],
    /// The bosses in each bay's corners that the lids are screwed to: their diameter, and the
    /// hole and depth for the M3 heat-set insert pressed into each from the top (the BOM's).
    pub lid_boss_diameter_mm: f64,
    pub lid_insert_hole_mm: f64,
    pub lid_insert_depth_mm: f64,
}

/// Pepper's head where the mount sits: its crown, in the `Head` frame (x forward, z up, origin
/// on the HeadPitch axis).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PepperHead {
    pub estimate: bool,
    pub source: String,
    /// The top of the crown, `[x, z]` in `Head`, metres.
    pub crown_top_m: [f64; 2],
    /// The crown's curvature (taken as a sphere around the mount's footprint), mm.
    pub crown_radius_mm: f64,
}

/// How far a calibrated camera pose may be from the CAD nominal before `calibrate --check`
/// fails.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationTolerance {
    pub source: String,
    pub tolerance_mm: f64,
    pub tolerance_deg: f64,
}

/// The lids' parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LidParams {
    pub estimate: bool,
    pub source: String,
    pub thickness_mm: f64,
    pub lip_depth_mm: f64,
    pub lip_wall_mm: f64,
    pub vent_slot_width_mm: f64,
    /// Slots over the Jetson (its fan's intake).
    pub vent_slot_count: u32,
    /// Slots in the battery lid, over the DC-DC converter (its heat).
    pub battery_vent_slot_count: u32,
    /// The hole for each M3 lid screw, through the plate over a corner boss.
    pub screw_clearance_mm: f64,
    /// The foam pad stuck under the battery lid over the battery (BOM), uncompressed.
    pub battery_pad_mm: f64,
    /// How far the pad may be squeezed `[least, most]`, as fractions of its thickness: less
    /// leaves the battery loose, more sets the foam for good.
    pub battery_pad_squeeze: [f64; 2],
}

/// Anything else that is bought.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Part {
    pub name: String,
    pub category: String,
    pub qty: u32,
    pub unit_price_eur: f64,
    pub supplier: String,
    pub part_number: String,
    pub mass_g: f64,
    pub estimate: bool,
    /// Where it is carried.
    pub location: Location,
}

/// Where a part is carried: its mass counts against that place's limit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Location {
    /// On Pepper's head, with the camera.
    Head,
    /// In or on the box on Pepper's back.
    Back,
    /// Not on the robot (charger, storage).
    OffRobot,
}

/// The masses Pepper may carry, per place.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MassLimits {
    pub estimate: bool,
    pub source: String,
    pub head_g: f64,
    pub back_g: f64,
}

/// The whole kit description.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Kit {
    pub budget_eur: f64,
    pub required_runtime_min: f64,
    pub printer: Printer,
    pub jetson: Jetson,
    pub camera: Camera,
    pub battery: Battery,
    pub dcdc: DcDc,
    pub power: Power,
    pub mount: MountParams,
    pub head: PepperHead,
    pub calibration: CalibrationTolerance,
    #[serde(rename = "box")]
    pub box_: BoxParams,
    pub lids: LidParams,
    pub mass_limits: MassLimits,
    pub parts: Vec<Part>,
}

/// Where a kit description came from.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum KitSource {
    /// The compiled-in default (`bom/kit.toml`).
    Builtin,
    /// A file.
    File(PathBuf),
}

impl std::fmt::Display for KitSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            KitSource::Builtin => f.write_str("built-in default (bom/kit.toml)"),
            KitSource::File(p) => write!(f, "{}", p.display()),
        }
    }
}

impl Kit {
    /// The compiled-in default kit.
    pub fn builtin() -> Kit {
        Kit::parse(DEFAULT_KIT_TOML, Path::new("bom/kit.toml")).expect("the built-in kit is valid")
    }

    /// Parses and validates a kit description; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Kit> {
        let de = toml::Deserializer::parse(text)
            .map_err(|e| Error::input(path, format!("not valid TOML: {}", e.to_string().trim_end())))?;
        let kit: Kit = serde_path_to_error::deserialize(de).map_err(|e| {
            let at = e.path().to_string();
            let inner = e.into_inner().message().trim_end().to_string();
            Error::input(path, format!("{at}: {inner}"))
                .with_hint("`pepper-kit kit init FILE` writes a complete kit description to start from")
        })?;
        kit.validate().map_err(|problems| Error::input(path, problems.join("; ")))?;
        Ok(kit)
    }

    /// The power mode `chosen` on the command line, else the `jetson.configured_mode` of the kit
    /// [`Kit::load`] finds from `explicit`.
    pub fn power_mode(chosen: Option<&str>, explicit: Option<&Path>) -> Result<String> {
        match chosen {
            Some(m) => Ok(m.to_string()),
            None => Ok(Kit::load(explicit)?.0.jetson.configured_mode),
        }
    }

    /// Loads `explicit`, else `./kit.toml` when it exists, else the built-in kit.
    pub fn load(explicit: Option<&Path>) -> Result<(Kit, KitSource)> {
        let path = match explicit {
            Some(p) => Some(p.to_path_buf()),
            None => Some(PathBuf::from(LOCAL_KIT_FILE)).filter(|p| p.is_file()),
        };
        match path {
            Some(path) => {
                let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
                let kit = Kit::parse(&text, &path)?;
                Ok((kit, KitSource::File(path)))
            }
            None => Ok((Kit::builtin(), KitSource::Builtin)),
        }
    }

    /// Checks values that parse but are impossible; each problem names its key path.
    pub fn validate(&self) -> std::result::Result<(), Vec<String>> {
        let problems = validate::problems(self);
        if problems.is_empty() { Ok(()) } else { Err(problems) }
    }

    /// The kit as a TOML document.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("the kit serialises")
    }

    /// A copy with `key=value` overrides applied (dotted key paths, TOML values; a value
    /// that is not TOML is taken as a string), validated again.
    pub fn with_overrides(&self, sets: &[String]) -> Result<Kit> {
        let mut doc = toml::Value::try_from(self).expect("the kit serialises");
        for set in sets {
            let (key, value) =
                set.split_once('=').ok_or_else(|| Error::usage(format!("--set '{set}': expected KEY=VALUE")))?;
            let key = key.trim();
            let value = parse_value(value.trim());
            set_path(&mut doc, key, value).map_err(|r| Error::usage(format!("--set {key}: {r}")))?;
        }
        let text = toml::to_string(&doc).expect("a TOML value serialises");
        Kit::parse(&text, Path::new("--set")).map_err(|e| match e {
            Error::BadInput { reason, .. } => Error::usage(format!("--set: {reason}")),
            other => other,
        })
    }

    /// The configured Jetson power mode.
    pub fn configured_mode(&self) -> &PowerMode {
        self.jetson
            .power_modes
            .iter()
            .find(|m| m.name == self.jetson.configured_mode)
            .expect("validated: the configured mode exists")
    }

    /// The names of the tables marked `estimate = true`.
    pub fn estimated_tables(&self) -> Vec<&'static str> {
        let flags = [
            ("printer", self.printer.estimate),
            ("jetson", self.jetson.estimate),
            ("camera", self.camera.estimate),
            ("battery", self.battery.estimate),
            ("dcdc", self.dcdc.estimate),
            ("power", self.power.estimate),
            ("mount", self.mount.estimate),
            ("box", self.box_.estimate),
            ("lids", self.lids.estimate),
            ("mass_limits", self.mass_limits.estimate),
            ("head", self.head.estimate),
        ];
        flags.iter().filter(|(_, e)| *e).map(|(n, _)| *n).collect()
    }
}

fn parse_value(text: &str) -> toml::Value {
    let wrapped = format!("v = {text}");
    match toml::from_str::<toml::Table>(&wrapped) {
        Ok(mut t) => t.remove("v").unwrap_or_else(|| toml::Value::String(text.to_string())),
        Err(_) => toml::Value::String(text.to_string()),
    }
}

fn set_path(doc: &mut toml::Value, key: &str, value: toml::Value) -> std::result::Result<(), String> {
    let mut parts = key.split('.').peekable();
    let mut cur = doc;
    while let Some(part) = parts.next() {
        let last = parts.peek().is_none();
        cur = match cur {
            toml::Value::Table(t) => {
                let slot =
                    t.get_mut(part).ok_or_else(|| format!("the kit has no key '{key}' ('{part}' is unknown)"))?;
                if last {
                    let same_kind = std::mem::discriminant(slot) == std::mem::discriminant(&value)
                        || matches!((&*slot, &value), (toml::Value::Float(_), toml::Value::Integer(_)));
                    if !same_kind {
                        return Err(format!("expected a value like {slot}, got {value}"));
                    }
                    *slot = match (&*slot, value) {
                        (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
                        (_, v) => v,
                    };
                    return Ok(());
                }
                slot
            }
            toml::Value::Array(a) => {
                let i: usize = part.parse().map_err(|_| format!("'{part}' is not an index"))?;
                let len = a.len();
                let slot = a.get_mut(i).ok_or_else(|| format!("index {i} out of range (len {len})"))?;
                if last {
                    *slot = value;
                    return Ok(());
                }
                slot
            }
            _ => return Err(format!("'{part}' is inside a value, not a table")),
        };
    }
    Err("empty key".to_string())
}
