//! `pepper-kit cad build|check|pose`: generate the printable parts, check them, and print the
//! camera's nominal pose on the mount.

use std::path::PathBuf;
use std::time::Instant;

use clap::{Args, Subcommand};

use super::Output;
use super::kit_cmd::KitArgs;
use crate::cad::{self, fit, slicer};
use crate::error::{Error, Result};
use crate::kit::Kit;

#[derive(Debug, Subcommand)]
pub enum CadCommand {
    /// Generate the STL and 3MF (with the print settings) files of every printed part, and STEP
    /// with --step.
    Build(BuildArgs),
    /// Check STL files: closed 2-manifold, one shell, volume, mass, up to date; and the fit checks.
    Check(CheckArgs),
    /// The nominal pose of camera_link (and the colour and depth optical frames) relative to the
    /// mount's base, or in Pepper's Head frame (--frame Head).
    Pose(PoseArgs),
    /// Render a preview picture (PNG) of every part, the kit put together and an exploded view, for the docs.
    Preview(PreviewArgs),
}

#[derive(Debug, Args)]
pub struct PoseArgs {
    #[command(flatten)]
    pub kit: KitSetArgs,
    /// The parent frame: the mount's base, or Pepper's Head (the mount on the crown, tilted by
    /// mount.tilt_deg: what `calibrate` checks against).
    #[arg(long, value_enum, default_value_t = PoseFrame::Mount)]
    pub frame: PoseFrame,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PoseFrame {
    Mount,
    #[value(name = "Head", alias = "head")]
    Head,
}

#[derive(Debug, Args)]
pub struct PreviewArgs {
    #[command(flatten)]
    pub kit: KitSetArgs,
    /// Output folder.
    #[arg(long, value_name = "DIR", default_value = cad::PREVIEW_DIR)]
    pub out: PathBuf,
    /// Picture size, pixels.
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    #[arg(long, default_value_t = 480)]
    pub height: u32,
}

#[derive(Debug, Args)]
pub struct KitSetArgs {
    #[command(flatten)]
    pub kit: KitArgs,
    /// Override a kit value for this run, e.g. --set printer.clearance_mm=0.4 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

impl KitSetArgs {
    fn load(&self) -> Result<Kit> {
        let (kit, _) = self.kit.load()?;
        if self.set.is_empty() { Ok(kit) } else { kit.with_overrides(&self.set) }
    }
}

#[derive(Debug, Args)]
pub struct BuildArgs {
    #[command(flatten)]
    pub kit: KitSetArgs,
    /// Output folder.
    #[arg(long, value_name = "DIR", default_value = cad::STL_DIR)]
    pub out: PathBuf,
    /// Also slice each part with prusa-slicer and keep filament use and print time in DIR/print.json.
    #[arg(long)]
    pub slice: bool,
    /// Also write each part as an exact solid in a STEP file, built by Open CASCADE (Debian's
    /// occt-draw and libocct-draw-dev).
    #[arg(long)]
    pub step: bool,
}

#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Folder with the STL files.
    #[arg(default_value = cad::STL_DIR)]
    pub dir: PathBuf,
    #[command(flatten)]
    pub kit: KitSetArgs,
}

pub fn run(cmd: CadCommand, out: &Output) -> Result<()> {
    match cmd {
        CadCommand::Build(args) => build(args, out),
        CadCommand::Check(args) => check(args, out),
        CadCommand::Preview(args) => preview(args, out),
        CadCommand::Pose(args) => pose(args, out),
    }
}

/// One frame's pose in the report of `cad pose`.
#[derive(serde::Serialize)]
struct FramePose {
    parent: &'static str,
    child: &'static str,
    translation_m: [f64; 3],
    quaternion_xyzw: [f64; 4],
    rpy_deg: [f64; 3],
}

impl FramePose {
    fn new(parent: &'static str, child: &'static str, p: &nalgebra::Isometry3<f64>) -> Self {
        let q = p.rotation;
        let (r, pi, y) = q.euler_angles();
        FramePose {
            parent,
            child,
            translation_m: p.translation.vector.into(),
            quaternion_xyzw: [q.i, q.j, q.k, q.w],
            rpy_deg: [r, pi, y].map(f64::to_degrees),
        }
    }
}

fn pose(args: PoseArgs, out: &Output) -> Result<()> {
    use crate::perception::frames::{color_optical_in_camera_link, depth_optical_in_camera_link};
    let kit = args.kit.load()?;
    let (parent, camera_link) = match args.frame {
        PoseFrame::Mount => ("mount", cad::camera_pose(&kit).isometry()),
        PoseFrame::Head => ("Head", cad::camera_in_head(&kit)),
    };
    let frames = [
        FramePose::new(parent, "camera_link", &camera_link),
        FramePose::new(parent, "camera_color_optical_frame", &(camera_link * color_optical_in_camera_link())),
        FramePose::new(parent, "camera_depth_optical_frame", &(camera_link * depth_optical_in_camera_link())),
    ];
    for f in &frames {
        out.record(f);
        out.text(format!(
            "{:<27} in {}: xyz = [{:.4}, {:.4}, {:.4}] m, rpy = [{:.2}, {:.2}, {:.2}] deg",
            f.child,
            f.parent,
            f.translation_m[0],
            f.translation_m[1],
            f.translation_m[2],
            f.rpy_deg[0],
            f.rpy_deg[1],
            f.rpy_deg[2]
        ));
    }
    Ok(())
}

fn build(args: BuildArgs, out: &Output) -> Result<()> {
    let kit = args.kit.load()?;
    let t0 = Instant::now();
    let parts = cad::build_all(&kit);
    let build_s = t0.elapsed().as_secs_f64();
    let paths = cad::write_parts(&kit, &parts, &args.out)?;
    let mut print = slicer::PrintFile::load(&args.out)?;
    for (part, path) in parts.iter().zip(&paths) {
        let report = part.mesh.check();
        let sliced = if args.slice {
            let r = slicer::slice(&kit, path)?;
            print.parts.insert(part.name.as_str().to_string(), r.clone());
            Some(r)
        } else {
            print.current(part.name.as_str(), &part.stl).cloned()
        };
        let step = if args.step {
            let csg = cad::parts::print_csg(&kit, part.name);
            let file = args.out.join(part.file_name_step());
            Some(cad::step::write_step(&csg, part.name.as_str(), &file, &cad::step::stl_sha256(&part.stl))?)
        } else {
            None
        };
        out.record(&serde_json::json!({
            "part": part.name.as_str(),
            "file": path,
            "file_3mf": args.out.join(part.file_name_3mf()),
            "triangles": report.triangles,
            "volume_mm3": report.volume_mm3,
            "closed": report.ok(),
            "slice": sliced,
            "step": step,
        }));
        out.text(format!(
            "{:<13} {:>6} triangles {:>9.0} mm^3  {}{}{}",
            part.name.as_str(),
            report.triangles,
            report.volume_mm3,
            path.display(),
            sliced.map(|s| format!("  {:.1} g, {} min", s.filament_g, s.print_time_s / 60)).unwrap_or_default(),
            step.map(|s| format!("  STEP: {} faces, exact {:.0} mm^3", s.faces, s.volume_mm3)).unwrap_or_default()
        ));
    }
    if args.slice {
        print.save(&args.out)?;
    }
    out.record(&serde_json::json!({"build_seconds": build_s}));
    out.text(format!("built {} parts in {:.2} s", parts.len(), build_s));
    Ok(())
}

fn check(args: CheckArgs, out: &Output) -> Result<()> {
    let kit = args.kit.load()?;
    let reports = cad::check_dir(&kit, &args.dir)?;
    let mut failed = Vec::new();
    for r in &reports {
        out.record(r);
        let [x, y, z] = r.bbox_mm;
        out.text(format!(
            "{:<13} {:>9.0} mm^3  {:>5.1} x {:>5.1} x {:>5.1} mm  {:>6.1} g solid  {}",
            r.part,
            r.volume_mm3,
            x,
            y,
            z,
            r.solid_mass_g,
            if r.ok { "ok".to_string() } else { format!("FAILED: {}", r.problems.join("; ")) }
        ));
        if !r.ok {
            failed.push(r.part.clone());
        }
    }
    for f in fit::fit_checks(&kit) {
        out.record(&f);
        out.text(format!("{:<26} {}  {}", f.name, if f.ok { "ok    " } else { "FAILED" }, f.detail));
        if !f.ok {
            failed.push(f.name.clone());
        }
    }
    if failed.is_empty() { Ok(()) } else { Err(Error::CheckFailed(format!("cad check failed: {}", failed.join(", ")))) }
}

fn preview(args: PreviewArgs, out: &Output) -> Result<()> {
    if args.width < 16 || args.height < 16 || args.width > 8192 || args.height > 8192 {
        return Err(Error::usage(format!(
            "a {}x{} picture: width and height must be 16 to 8192",
            args.width, args.height
        )));
    }
    let kit = args.kit.load()?;
    for part in cad::build_all(&kit) {
        let img = cad::preview::render(&part.mesh, args.width, args.height);
        let path = args.out.join(format!("{}.png", part.name.as_str()));
        super::images::write_atomic(&img, &path)?;
        out.record(&serde_json::json!({"part": part.name.as_str(), "preview": path}));
        out.text(format!("{:<13} {}", part.name.as_str(), path.display()));
    }
    for view in cad::assembly::View::ALL {
        let name = view.as_str();
        let img = cad::assembly::render(&kit, view, args.width, args.height);
        let path = args.out.join(format!("{name}.png"));
        super::images::write_atomic(&img, &path)?;
        out.record(&serde_json::json!({"picture": name, "preview": path}));
        out.text(format!("{name:<13} {}", path.display()));
    }
    Ok(())
}
