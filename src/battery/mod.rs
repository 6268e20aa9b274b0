//! The battery budget: how long the external LiPo runs the Jetson and the camera in each
//! Jetson power mode, in two cases:
//! - **nominal**: the labelled capacity, the converter's typical efficiency, the camera's
//!   typical draw and the mode's average;
//! - **worst**: the capacity the worst pack still delivers, the converter's lowest efficiency,
//!   the camera at its peak and the carrier board's extras (SSD, Wi-Fi, fan) at their most.
//!
//! Usable energy = capacity x nominal voltage x usable depth of discharge; the load (at the
//! converter's output) is taken from the battery through the converter's efficiency. A mode
//! meets the requirement only when its worst case lasts: the worst case is what a technician
//! meets with an old pack on a warm day.

pub mod load;
pub mod measure;
pub mod plot;
pub mod sampler;

use serde::Serialize;

use crate::kit::Kit;

/// Usable energy of the pack in Wh.
pub fn usable_energy_wh(capacity_mah: f64, nominal_v: f64, usable_dod: f64) -> f64 {
    capacity_mah / 1000.0 * nominal_v * usable_dod
}

/// Minutes a `load_w` load runs from `energy_wh` through a converter of `efficiency`.
pub fn runtime_min(energy_wh: f64, load_w: f64, efficiency: f64) -> f64 {
    energy_wh * efficiency / load_w * 60.0
}

/// The largest average load that still runs `minutes` (the inverse of [`runtime_min`]).
pub fn max_load_w(energy_wh: f64, efficiency: f64, minutes: f64) -> f64 {
    energy_wh * efficiency * 60.0 / minutes
}

/// The usable energy needed to run `load_w` for `minutes` through `efficiency` (the inverse of
/// [`runtime_min`] in the energy).
pub fn energy_needed_wh(load_w: f64, efficiency: f64, minutes: f64) -> f64 {
    load_w * minutes / 60.0 / efficiency
}

/// The conditions of one case of the budget.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Case {
    /// Usable energy of the pack in this case.
    pub usable_energy_wh: f64,
    pub converter_efficiency: f64,
    pub camera_power_w: f64,
    /// What the carrier board, SSD, Wi-Fi and fan add to the mode's average.
    pub extras_w: f64,
    /// The largest average load (Jetson + camera + extras) that meets the requirement.
    pub max_load_w: f64,
}

impl Case {
    fn nominal(kit: &Kit) -> Case {
        let b = &kit.battery;
        let energy = usable_energy_wh(b.capacity_mah, b.nominal_v(), b.usable_dod);
        Case::new(kit, energy, kit.dcdc.efficiency, kit.camera.power_w_typical, 0.0)
    }

    fn worst(kit: &Kit) -> Case {
        let b = &kit.battery;
        let energy = usable_energy_wh(b.capacity_mah * b.capacity_worst_fraction, b.nominal_v(), b.usable_dod);
        Case::new(kit, energy, kit.dcdc.efficiency_worst, kit.camera.power_w_peak, kit.jetson.extras_worst_w)
    }

    fn new(kit: &Kit, energy: f64, efficiency: f64, camera_w: f64, extras_w: f64) -> Case {
        Case {
            usable_energy_wh: energy,
            converter_efficiency: efficiency,
            camera_power_w: camera_w,
            extras_w,
            max_load_w: max_load_w(energy, efficiency, kit.required_runtime_min),
        }
    }

    /// The load and the runtime of a mode drawing `mode_w` on average.
    fn run(&self, mode_w: f64) -> Runtime {
        let power_w = mode_w + self.camera_power_w + self.extras_w;
        Runtime { power_w, runtime_min: runtime_min(self.usable_energy_wh, power_w, self.converter_efficiency) }
    }
}

/// A load and how long the pack runs it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Runtime {
    /// Jetson + camera (+ extras), at the converter's output.
    pub power_w: f64,
    pub runtime_min: f64,
}

/// One power mode's line of the budget.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ModeBudget {
    pub name: String,
    pub nominal: Runtime,
    pub worst: Runtime,
    /// Whether the worst case lasts the required minutes.
    pub meets_requirement: bool,
    /// The smallest labelled capacity (same chemistry and cells) whose worst case would last.
    pub min_capacity_mah: f64,
}

/// The whole budget (this is also the `--json` shape of `battery budget`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Budget {
    pub modes: Vec<ModeBudget>,
    pub configured_mode: String,
    /// The configured mode's runtimes.
    pub nominal_runtime_min: f64,
    pub worst_runtime_min: f64,
    pub required_min: f64,
    /// Whether the configured mode's worst case lasts.
    pub meets_requirement: bool,
    /// The modes whose worst case lasts, in the kit's order.
    pub modes_meeting_requirement: Vec<String>,
    pub nominal: Case,
    pub worst: Case,
}

/// The budget of `kit`, with `mode` as the configured mode (else the kit's).
pub fn budget(kit: &Kit, mode: Option<&str>) -> std::result::Result<Budget, String> {
    let (nominal, worst) = (Case::nominal(kit), Case::worst(kit));
    let req = kit.required_runtime_min;
    let b = &kit.battery;
    // Energy per labelled mAh in the worst case, for the capacity a mode would need.
    let worst_wh_per_mah = usable_energy_wh(b.capacity_worst_fraction, b.nominal_v(), b.usable_dod);
    let modes: Vec<ModeBudget> = kit
        .jetson
        .power_modes
        .iter()
        .map(|m| {
            let w = worst.run(m.power_w);
            ModeBudget {
                name: m.name.clone(),
                nominal: nominal.run(m.power_w),
                worst: w,
                meets_requirement: w.runtime_min >= req,
                min_capacity_mah: energy_needed_wh(w.power_w, worst.converter_efficiency, req) / worst_wh_per_mah,
            }
        })
        .collect();
    let configured = mode.unwrap_or(&kit.jetson.configured_mode);
    let chosen = modes.iter().find(|m| m.name == configured).ok_or_else(|| {
        let names: Vec<&str> = modes.iter().map(|m| m.name.as_str()).collect();
        format!("no power mode '{configured}' (the kit has {})", names.join(", "))
    })?;
    Ok(Budget {
        configured_mode: chosen.name.clone(),
        nominal_runtime_min: chosen.nominal.runtime_min,
        worst_runtime_min: chosen.worst.runtime_min,
        meets_requirement: chosen.meets_requirement,
        required_min: req,
        modes_meeting_requirement: modes.iter().filter(|m| m.meets_requirement).map(|m| m.name.clone()).collect(),
        nominal,
        worst,
        modes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runtime_and_max_load_are_inverse() {
        let e = usable_energy_wh(2200.0, 11.1, 0.8);
        let p = max_load_w(e, 0.9, 70.0);
        assert!((runtime_min(e, p, 0.9) - 70.0).abs() < 1e-9);
        assert!((energy_needed_wh(p, 0.9, 70.0) - e).abs() < 1e-9);
    }

    #[test]
    fn doubling_the_load_halves_the_runtime() {
        let e = usable_energy_wh(5000.0, 14.8, 0.7);
        let a = runtime_min(e, 10.0, 0.85);
        let b = runtime_min(e, 20.0, 0.85);
        assert!((a / b - 2.0).abs() < 1e-12);
    }

    #[test]
    fn the_worst_case_is_never_longer_than_the_nominal_and_the_smallest_pack_just_lasts() {
        let kit = Kit::builtin();
        let b = budget(&kit, None).unwrap();
        for m in &b.modes {
            assert!(m.worst.runtime_min < m.nominal.runtime_min, "{m:?}");
            // A pack of exactly the smallest capacity runs the worst case for the requirement.
            let mut bigger = kit.clone();
            bigger.battery.capacity_mah = m.min_capacity_mah;
            let again = budget(&bigger, Some(&m.name)).unwrap();
            assert!((again.worst_runtime_min - b.required_min).abs() < 1e-6, "{}", again.worst_runtime_min);
        }
    }
}
