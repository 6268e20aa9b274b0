//! The technician's commands (kit, BOM, CAD, battery, flashing, facts and provisioning over
//! SSH), only in the `host` build: one cut point, so the robot's binary (built without the
//! feature) has none of their code or crates. Their modules stay beside the others in `cli/`.

use clap::Subcommand;

use crate::config::Settings;
use crate::error::Result;
// The command modules below reach these as `super::...`.
use super::{ModelArgs, Output, images, output, parse_size};

#[path = "battery_cmd.rs"]
mod battery_cmd;
#[path = "bom_cmd.rs"]
mod bom_cmd;
#[path = "cad_cmd.rs"]
mod cad_cmd;
#[path = "calibrate_cmd.rs"]
mod calibrate_cmd;
#[path = "calibrate_live.rs"]
mod calibrate_live;
#[path = "connect.rs"]
pub(super) mod connect;
#[path = "deploy_cmd.rs"]
mod deploy_cmd;
#[path = "doctor_cmd.rs"]
mod doctor_cmd;
#[path = "facts_cmd.rs"]
mod facts_cmd;
#[path = "flash_cmd.rs"]
mod flash_cmd;
#[path = "kit_cmd.rs"]
mod kit_cmd;
#[path = "model_device.rs"]
pub(super) mod model_device;
#[path = "provision_cmd.rs"]
mod provision_cmd;

#[derive(Debug, Subcommand)]
pub enum HostCommands {
    /// The kit description: components, printer, printed parts, battery.
    #[command(subcommand)]
    Kit(kit_cmd::KitCommand),
    /// The bill of materials and the budget check.
    Bom(bom_cmd::BomArgs),
    /// The printable parts: generate, check, camera pose.
    #[command(subcommand)]
    Cad(cad_cmd::CadCommand),
    /// The external battery's runtime budget.
    #[command(subcommand)]
    Battery(battery_cmd::BatteryCommand),
    /// Measure the head camera's pose in Pepper's Head frame (AprilTag, hand-eye) and check the mount.
    Calibrate(calibrate_cmd::CalibrateArgs),
    /// Flash the Jetson: list drives, write an SD-card image, flash the L4T BSP in recovery mode.
    #[command(subcommand)]
    Flash(flash_cmd::FlashCommand),
    /// Facts about a Jetson (local or over SSH): L4T, JetPack, power mode, RealSense link, ...
    Facts(facts_cmd::FactsArgs),
    /// Provision Jetsons over SSH, idempotently (--check for a dry run).
    Provision(provision_cmd::ProvisionArgs),
    /// Check a running kit end to end: each check passes, fails with the fix, or is skipped with why.
    Doctor(doctor_cmd::DoctorArgs),
    /// Deploy a release to the Jetson: upload, atomic switch, health check, rollback when unhealthy.
    Deploy(deploy_cmd::DeployArgs),
}

/// Runs one of the technician's commands.
pub fn run(cmd: HostCommands, settings: &Settings, out: &Output) -> Result<()> {
    match cmd {
        HostCommands::Kit(cmd) => kit_cmd::run(cmd, out),
        HostCommands::Bom(args) => bom_cmd::run(args, out),
        HostCommands::Cad(cmd) => cad_cmd::run(cmd, out),
        HostCommands::Battery(cmd) => battery_cmd::run(cmd, settings, out),
        HostCommands::Calibrate(args) => calibrate_cmd::run(args, settings, out),
        HostCommands::Flash(cmd) => flash_cmd::run(cmd, settings, out),
        HostCommands::Facts(args) => facts_cmd::run(args, settings, out),
        HostCommands::Provision(args) => provision_cmd::run(args, settings, out),
        HostCommands::Doctor(args) => doctor_cmd::run(args, settings, out),
        HostCommands::Deploy(args) => deploy_cmd::run(args, settings, out),
    }
}
