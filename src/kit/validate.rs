//! Values that parse but cannot be right: non-positive sizes, fractions outside (0, 1],
//! voltages out of order, an unknown configured power mode. Every problem names its key path.
//! The kit is data: whether the parts derived from it fit the printer's bed is the CAD's
//! question (`cad check`'s `parts_fit_the_bed`), so nothing here needs `cad`'s layout.

use super::Kit;

/// ISO M2.5's major diameter: the board's screws.
const M2_5_MAJOR_MM: f64 = 2.5;

struct Problems(Vec<String>);

impl Problems {
    fn positive(&mut self, key: &str, v: f64) {
        if !(v.is_finite() && v > 0.0) {
            self.0.push(format!("{key} = {v}: must be a positive number"));
        }
    }
    fn non_negative(&mut self, key: &str, v: f64) {
        if !(v.is_finite() && v >= 0.0) {
            self.0.push(format!("{key} = {v}: must not be negative"));
        }
    }
    fn positive_all(&mut self, key: &str, v: &[f64]) {
        for (i, x) in v.iter().enumerate() {
            self.positive(&format!("{key}[{i}]"), *x);
        }
    }
    fn fraction(&mut self, key: &str, v: f64) {
        if !(v > 0.0 && v <= 1.0) {
            self.0.push(format!("{key} = {v}: must be in (0, 1]"));
        }
    }
    fn check(&mut self, ok: bool, msg: impl FnOnce() -> String) {
        if !ok {
            self.0.push(msg());
        }
    }
}

/// Every problem of `kit`, empty when it is valid.
pub(super) fn problems(kit: &Kit) -> Vec<String> {
    let mut p = Problems(Vec::new());
    p.positive("budget_eur", kit.budget_eur);
    p.positive("required_runtime_min", kit.required_runtime_min);

    let pr = &kit.printer;
    p.positive("printer.nozzle_mm", pr.nozzle_mm);
    let cam = &kit.camera;
    p.positive("camera.usb_c_from_front_mm", cam.usb_c_from_front_mm);
    p.positive_all("camera.usb_plug_mm", &cam.usb_plug_mm);
    p.positive_all("camera.usb_right_angle_plug_mm", &cam.usb_right_angle_plug_mm);
    p.positive("camera.usb_right_angle_out_mm", cam.usb_right_angle_out_mm);
    p.positive("printer.layer_height_mm", pr.layer_height_mm);
    p.check(pr.layer_height_mm <= 0.8 * pr.nozzle_mm, || {
        format!(
            "printer.layer_height_mm = {}: must be at most 80 % of the nozzle ({} mm)",
            pr.layer_height_mm, pr.nozzle_mm
        )
    });
    p.non_negative("printer.clearance_mm", pr.clearance_mm);
    p.positive("printer.min_wall_mm", pr.min_wall_mm);
    p.check(pr.min_wall_mm >= pr.nozzle_mm, || {
        format!("printer.min_wall_mm = {}: thinner than one line of the {} mm nozzle", pr.min_wall_mm, pr.nozzle_mm)
    });
    p.positive_all("printer.bed_mm", &pr.bed_mm);
    p.positive("printer.filament_diameter_mm", pr.filament_diameter_mm);
    p.positive("printer.filament_density_g_cm3", pr.filament_density_g_cm3);
    p.non_negative("printer.filament_price_eur_per_kg", pr.filament_price_eur_per_kg);
    p.non_negative("printer.brim_mm", pr.brim_mm);
    p.check(pr.infill_percent <= 100, || {
        format!("printer.infill_percent = {}: must be at most 100", pr.infill_percent)
    });
    p.check(pr.perimeters >= 1, || "printer.perimeters = 0: must be at least 1".to_string());

    let j = &kit.jetson;
    p.non_negative("jetson.price_eur", j.price_eur);
    p.non_negative("jetson.mass_g", j.mass_g);
    p.positive_all("jetson.size_mm", &j.size_mm);
    p.positive("jetson.hole_diameter_mm", j.hole_diameter_mm);
    p.positive("jetson.pcb_thickness_mm", j.pcb_thickness_mm);
    p.non_negative("jetson.below_board_mm", j.below_board_mm);
    p.non_negative("jetson.heatsink_headroom_mm", j.heatsink_headroom_mm);
    p.non_negative("jetson.extras_worst_w", j.extras_worst_w);
    p.check(j.hole_diameter_mm > M2_5_MAJOR_MM, || {
        format!("jetson.hole_diameter_mm = {}: an M2.5 screw does not pass", j.hole_diameter_mm)
    });
    for (i, [x, y]) in j.holes_mm.iter().enumerate() {
        let r = j.hole_diameter_mm / 2.0;
        p.check(*x - r >= 0.0 && *x + r <= j.size_mm[0] && *y - r >= 0.0 && *y + r <= j.size_mm[1], || {
            format!("jetson.holes_mm[{i}] = [{x}, {y}]: outside the {} x {} mm board", j.size_mm[0], j.size_mm[1])
        });
    }
    for (i, c) in j.connectors.iter().enumerate() {
        p.positive_all(&format!("jetson.connectors[{i}].plug_mm"), &c.plug_mm);
        p.positive(&format!("jetson.connectors[{i}].top_mm"), c.top_mm);
        p.check((0.0..=j.size_mm[0]).contains(&c.along_mm), || {
            format!("jetson.connectors[{i}].along_mm = {}: not on the {} mm edge", c.along_mm, j.size_mm[0])
        });
    }
    p.check(!j.power_modes.is_empty(), || "jetson.power_modes: at least one mode is needed".to_string());
    for (i, m) in j.power_modes.iter().enumerate() {
        p.positive(&format!("jetson.power_modes[{i}].power_w"), m.power_w);
        p.check(!m.name.trim().is_empty(), || format!("jetson.power_modes[{i}].name: empty"));
        p.check(j.power_modes[..i].iter().all(|o| o.name != m.name), || {
            format!("jetson.power_modes[{i}].name = {:?}: defined twice", m.name)
        });
    }
    p.check(j.power_modes.iter().any(|m| m.name == j.configured_mode), || {
        let names: Vec<&str> = j.power_modes.iter().map(|m| m.name.as_str()).collect();
        format!(
            "jetson.configured_mode = {:?}: not one of jetson.power_modes ({})",
            j.configured_mode,
            names.join(", ")
        )
    });

    let c = &kit.camera;
    p.non_negative("camera.price_eur", c.price_eur);
    p.non_negative("camera.mass_g", c.mass_g);
    p.positive_all("camera.size_mm", &c.size_mm);
    p.positive("camera.rear_hole_spacing_mm", c.rear_hole_spacing_mm);
    p.check(c.rear_hole_spacing_mm < c.size_mm[1], || {
        format!("camera.rear_hole_spacing_mm = {}: wider than the camera ({} mm)", c.rear_hole_spacing_mm, c.size_mm[1])
    });
    p.check(c.rear_hole_height_mm > 0.0 && c.rear_hole_height_mm < c.size_mm[2], || {
        format!(
            "camera.rear_hole_height_mm = {}: must be inside the camera's {} mm height",
            c.rear_hole_height_mm, c.size_mm[2]
        )
    });
    p.positive("camera.rear_hole_max_insertion_mm", c.rear_hole_max_insertion_mm);
    p.positive("camera.tripod_max_insertion_mm", c.tripod_max_insertion_mm);
    p.check(c.tripod_from_front_mm > 0.0 && c.tripod_from_front_mm < c.size_mm[0], || {
        format!(
            "camera.tripod_from_front_mm = {}: must be inside the camera's {} mm depth",
            c.tripod_from_front_mm, c.size_mm[0]
        )
    });
    p.non_negative("camera.power_w_typical", c.power_w_typical);
    p.check(c.power_w_peak >= c.power_w_typical, || {
        format!("camera.power_w_peak = {}: below the typical {} W", c.power_w_peak, c.power_w_typical)
    });

    let b = &kit.battery;
    p.non_negative("battery.price_eur", b.price_eur);
    p.non_negative("battery.mass_g", b.mass_g);
    p.check(b.cells >= 1, || "battery.cells = 0: must be at least 1".to_string());
    p.positive("battery.capacity_mah", b.capacity_mah);
    p.positive("battery.cell_min_v", b.cell_min_v);
    p.check(b.cell_min_v < b.cell_nominal_v && b.cell_nominal_v < b.cell_max_v, || {
        format!(
            "battery.cell_nominal_v = {}: must lie between cell_min_v ({}) and cell_max_v ({})",
            b.cell_nominal_v, b.cell_min_v, b.cell_max_v
        )
    });
    p.fraction("battery.usable_dod", b.usable_dod);
    p.fraction("battery.capacity_worst_fraction", b.capacity_worst_fraction);
    p.positive_all("battery.size_mm", &b.size_mm);

    let d = &kit.dcdc;
    p.non_negative("dcdc.price_eur", d.price_eur);
    p.non_negative("dcdc.mass_g", d.mass_g);
    p.fraction("dcdc.efficiency", d.efficiency);
    p.fraction("dcdc.efficiency_worst", d.efficiency_worst);
    p.check(d.efficiency_worst <= d.efficiency, || {
        format!("dcdc.efficiency_worst = {}: above the typical {}", d.efficiency_worst, d.efficiency)
    });
    p.positive("dcdc.output_v", d.output_v);
    p.check(d.input_v[0] > 0.0 && d.input_v[0] < d.input_v[1], || {
        format!("dcdc.input_v = {:?}: must be [min, max] with 0 < min < max", d.input_v)
    });

    let w = &kit.power;
    p.positive("power.cutoff_cell_v", w.cutoff_cell_v);
    p.positive("power.alarm_cell_v", w.alarm_cell_v);
    p.positive("power.fuse_a", w.fuse_a);
    p.fraction("power.fuse_derating", w.fuse_derating);
    p.positive("power.switch_rating_a", w.switch_rating_a);
    p.positive_all("power.switch_cutout_mm", &w.switch_cutout_mm);
    p.positive("power.switch_depth_mm", w.switch_depth_mm);
    p.check(w.switch_bezel_mm[0] > w.switch_cutout_mm[0] && w.switch_bezel_mm[1] > w.switch_cutout_mm[1], || {
        format!(
            "power.switch_bezel_mm = {:?}: must be larger than the cut-out {:?}, or the switch falls through",
            w.switch_bezel_mm, w.switch_cutout_mm
        )
    });
    p.check(w.switch_panel_mm[0] > 0.0 && w.switch_panel_mm[0] <= w.switch_panel_mm[1], || {
        format!("power.switch_panel_mm = {:?}: must be [min, max] with 0 < min <= max", w.switch_panel_mm)
    });
    p.positive("power.jetson_input_max_a", w.jetson_input_max_a);
    p.check(w.jetson_input_v[0] > 0.0 && w.jetson_input_v[0] < w.jetson_input_v[1], || {
        format!("power.jetson_input_v = {:?}: must be [min, max] with 0 < min < max", w.jetson_input_v)
    });
    for (i, wire) in w.wires.iter().enumerate() {
        for (end, t) in [("from", &wire.from), ("to", &wire.to)] {
            p.check(super::power::terminal(t).is_some(), || {
                let known: Vec<String> = super::power::DEVICES
                    .iter()
                    .flat_map(|(d, ts)| ts.iter().map(move |t| format!("{d}:{t}")))
                    .collect();
                format!("power.wires[{i}].{end} = {t:?}: not a terminal (one of {})", known.join(", "))
            });
        }
        p.positive(&format!("power.wires[{i}].length_mm"), wire.length_mm);
        p.check(!wire.colour.trim().is_empty(), || format!("power.wires[{i}].colour: empty"));
    }
    p.positive_all("dcdc.size_mm", &d.size_mm);

    let m = &kit.mount;
    for (k, v) in [
        ("base_thickness_mm", m.base_thickness_mm),
        ("upright_thickness_mm", m.upright_thickness_mm),
        ("tab_length_mm", m.tab_length_mm),
        ("width_mm", m.width_mm),
        ("saddle_radius_mm", m.saddle_radius_mm),
        ("saddle_min_thickness_mm", m.saddle_min_thickness_mm),
        ("m3_clearance_mm", m.m3_clearance_mm),
        ("m3_counterbore_diameter_mm", m.m3_counterbore_diameter_mm),
        ("tripod_clearance_mm", m.tripod_clearance_mm),
        ("tripod_counterbore_diameter_mm", m.tripod_counterbore_diameter_mm),
        ("camera_screw_spacing_mm", m.camera_screw_spacing_mm),
        ("camera_screw_height_mm", m.camera_screw_height_mm),
        ("tripod_hole_from_front_mm", m.tripod_hole_from_front_mm),
        ("tripod_screw_head_diameter_mm", m.tripod_screw_head_diameter_mm),
        ("tripod_screw_head_height_mm", m.tripod_screw_head_height_mm),
        ("tripod_screw_length_mm", m.tripod_screw_length_mm),
    ] {
        p.positive(&format!("mount.{k}"), v);
    }
    p.non_negative("mount.m3_counterbore_depth_mm", m.m3_counterbore_depth_mm);
    p.non_negative("mount.pad_thickness_mm", m.pad_thickness_mm);
    p.check((0.0..=30.0).contains(&m.tilt_deg), || {
        format!("mount.tilt_deg = {}: expected 0-30 degrees down (the camera must still see faces)", m.tilt_deg)
    });
    p.positive("head.crown_radius_mm", kit.head.crown_radius_mm);
    p.check(kit.head.crown_top_m.iter().all(|v| v.is_finite()), || "head.crown_top_m: not finite".to_string());
    p.positive("calibration.tolerance_mm", kit.calibration.tolerance_mm);
    p.positive("calibration.tolerance_deg", kit.calibration.tolerance_deg);
    p.non_negative("mount.tripod_counterbore_depth_mm", m.tripod_counterbore_depth_mm);

    let x = &kit.box_;
    for (k, v) in [
        ("wall_mm", x.wall_mm),
        ("floor_mm", x.floor_mm),
        ("partition_mm", x.partition_mm),
        ("standoff_height_mm", x.standoff_height_mm),
        ("standoff_diameter_mm", x.standoff_diameter_mm),
        ("insert_hole_mm", x.insert_hole_mm),
        ("insert_depth_mm", x.insert_depth_mm),
        ("vent_slot_width_mm", x.vent_slot_width_mm),
        ("cable_hole_diameter_mm", x.cable_hole_diameter_mm),
    ] {
        p.positive(&format!("box.{k}"), v);
    }
    p.non_negative("box.jetson_margin_mm", x.jetson_margin_mm);
    p.non_negative("box.battery_margin_mm", x.battery_margin_mm);
    p.non_negative("box.wiring_strip_mm", x.wiring_strip_mm);
    for (k, v) in [
        ("lid_boss_diameter_mm", x.lid_boss_diameter_mm),
        ("lid_insert_hole_mm", x.lid_insert_hole_mm),
        ("lid_insert_depth_mm", x.lid_insert_depth_mm),
    ] {
        p.positive(&format!("box.{k}"), v);
    }
    p.check(x.lid_insert_hole_mm < x.lid_boss_diameter_mm, || {
        format!(
            "box.lid_insert_hole_mm = {}: not smaller than the boss (box.lid_boss_diameter_mm = {})",
            x.lid_insert_hole_mm, x.lid_boss_diameter_mm
        )
    });
    p.non_negative("box.io_opening_margin_mm", x.io_opening_margin_mm);
    p.check(x.standoffs_mm.len() == j.holes_mm.len(), || {
        format!("box.standoffs_mm has {} standoffs for the board's {} holes", x.standoffs_mm.len(), j.holes_mm.len())
    });
    p.check(x.insert_depth_mm < x.standoff_height_mm + x.floor_mm - 0.8, || {
        format!(
            "box.insert_depth_mm = {}: deeper than the standoff and the floor under it leave ({} mm)",
            x.insert_depth_mm,
            x.standoff_height_mm + x.floor_mm - 0.8
        )
    });
    p.positive_all("box.strap_slot_mm", &x.strap_slot_mm);
    p.check(x.insert_hole_mm < x.standoff_diameter_mm, || {
        format!(
            "box.insert_hole_mm = {}: not smaller than the standoff ({} mm)",
            x.insert_hole_mm, x.standoff_diameter_mm
        )
    });

    let l = &kit.lids;
    p.positive("lids.thickness_mm", l.thickness_mm);
    p.positive("lids.lip_depth_mm", l.lip_depth_mm);
    p.positive("lids.lip_wall_mm", l.lip_wall_mm);
    p.positive("lids.vent_slot_width_mm", l.vent_slot_width_mm);
    p.positive("lids.screw_clearance_mm", l.screw_clearance_mm);
    p.positive("lids.battery_pad_mm", l.battery_pad_mm);
    let [least, most] = l.battery_pad_squeeze;
    p.check(0.0 < least && least < most && most < 1.0, || {
        format!("lids.battery_pad_squeeze = [{least}, {most}]: must be fractions with 0 < least < most < 1")
    });
    let [low, high] = kit.battery.height_range_mm;
    p.check(0.0 < low && low <= kit.battery.size_mm[2] && kit.battery.size_mm[2] <= high, || {
        format!(
            "battery.height_range_mm = [{low}, {high}]: must hold the pack's own height ({} mm, battery.size_mm)",
            kit.battery.size_mm[2]
        )
    });

    p.positive("mass_limits.head_g", kit.mass_limits.head_g);
    p.positive("mass_limits.back_g", kit.mass_limits.back_g);

    for (i, part) in kit.parts.iter().enumerate() {
        p.non_negative(&format!("parts[{i}].unit_price_eur"), part.unit_price_eur);
        p.non_negative(&format!("parts[{i}].mass_g"), part.mass_g);
        p.check(part.qty >= 1, || format!("parts[{i}].qty = 0: must be at least 1"));
        p.check(!part.category.trim().is_empty(), || format!("parts[{i}].category: empty"));
    }

    p.0
}
