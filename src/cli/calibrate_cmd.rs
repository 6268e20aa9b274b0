//! `pepper-kit calibrate`: the head camera's pose in Pepper's `Head` frame from a static
//! AprilTag seen while the head moves (see docs/calibration.md and [`crate::calibrate`]).
//! Offline from a views folder (`--views DIR`) or a bag (`--bag FILE`), or live on a ROS
//! master (`--ros`, [`super::calibrate_live`]); `--plan` prints the head poses to take.
//!
//! The three sources differ only in how views are collected: each gives the same
//! [`Measurer`] its images and head angles, and the measured views go through one
//! [`finish`]: the solve, the depth check, the files and the report.

use std::path::{Path, PathBuf};

use clap::Args;
use image::{ImageBuffer, Luma};

use super::Output;
use super::calibrate_live;
use super::kit_cmd::KitArgs;
use super::output::write_text_atomic;
use crate::calibrate::measure::{Measurer, size_mismatch};
use crate::calibrate::observability;
use crate::calibrate::solve::{self, Measured, Options, Report};
use crate::calibrate::verdict::Tolerances;
use crate::calibrate::views::{self, Settling, ViewsFolder};
use crate::calibrate::{bag_views, output};
use crate::config::Settings;
use crate::error::{Error, Result};
use crate::perception::camera::Intrinsics;
use crate::ros::names::RosNames;

#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// A views folder: camera_info.yaml, color/NNNNNN.png, optional depth/NNNNNN.png (mm),
    /// stamps.txt and joints.csv (see docs/calibration.md).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["bag", "ros"])]
    pub views: Option<PathBuf>,
    /// A recorded ROS1 bag: colour, its camera_info, /joint_states, optionally aligned depth.
    #[arg(long, value_name = "FILE", conflicts_with = "ros")]
    pub bag: Option<PathBuf>,
    /// The colour topic (bag, live) [default: ros.color_topic, /camera/color/image_raw].
    #[arg(long, value_name = "TOPIC")]
    pub color_topic: Option<String>,
    /// The colour camera_info topic [default: ros.color_info_topic, /camera/color/camera_info].
    #[arg(long, value_name = "TOPIC")]
    pub info_topic: Option<String>,
    /// The bag's aligned depth topic (16UC1, mm; optional in the bag) [default:
    /// ros.aligned_depth_topic, /camera/aligned_depth_to_color/image_raw].
    #[arg(long, value_name = "TOPIC")]
    pub depth_topic: Option<String>,
    /// The joint states topic [default: ros.joint_states_topic, /joint_states].
    #[arg(long, value_name = "TOPIC")]
    pub joints_topic: Option<String>,
    /// From a bag, keep at most one settled frame per this many seconds.
    #[arg(long, default_value_t = 0.5, value_name = "S")]
    pub min_interval: f64,
    /// Live on a ROS master: the colour camera, its camera_info and naoqi_driver's
    /// /joint_states; the head driven through the plan (--drive, the default) or moved by hand
    /// (--manual).
    #[arg(long)]
    pub ros: bool,
    /// The ROS master [default: $ROS_MASTER_URI, http://localhost:11311].
    #[arg(long, value_name = "URI", requires = "ros")]
    pub master: Option<String>,
    /// Live: drive the head through the plan's poses on naoqi_driver's /joint_angles (the default).
    #[arg(long, requires = "ros", conflicts_with = "manual")]
    pub drive: bool,
    /// Live: the technician moves the head by hand (stiffness off); a view whenever it has
    /// settled at a new pose.
    #[arg(long, requires = "ros")]
    pub manual: bool,
    /// Live: stop collecting after this many good views [default: the plan's pose count].
    #[arg(long, value_name = "N", requires = "ros")]
    pub views_needed: Option<usize>,
    /// Live: write the views used as a views folder (re-solve it with --views DIR).
    #[arg(long, value_name = "DIR", requires = "ros")]
    pub save_views: Option<PathBuf>,
    /// Live: seconds to wait for each topic's first message (and for a silent one), and, driving,
    /// for the head to reach and settle at each pose.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    pub timeout: f64,
    /// Live, --drive: the head's speed, a fraction of its top speed (naoqi's `speed`, 0..1).
    #[arg(long, default_value_t = 0.1, value_name = "F")]
    pub speed: f64,
    /// Live, --drive: how close to a commanded pose the head must come, degrees.
    #[arg(long, default_value_t = 2.0, value_name = "DEG")]
    pub reach_deg: f64,
    /// Live, --manual: how far a new pose must be from those tried (the head's rotation), degrees.
    #[arg(long, default_value_t = 5.0, value_name = "DEG")]
    pub min_step_deg: f64,
    /// Live, --manual: how long the session may take; it then stops, keeping the views so far
    /// (--save-views), minutes.
    #[arg(long, default_value_t = 15.0, value_name = "MIN")]
    pub max_minutes: f64,
    /// Print the default head pose set to take views at, and exit.
    #[arg(long)]
    pub plan: bool,
    /// The tag family.
    #[arg(long, default_value = "tag36h11", value_name = "FAMILY")]
    pub tag_family: String,
    /// The tag's id [default: the first one seen].
    #[arg(long, value_name = "ID")]
    pub tag_id: Option<usize>,
    /// The edge of the tag's black square, metres (measure the print).
    #[arg(long, value_name = "M")]
    pub tag_size: Option<f64>,
    #[command(flatten)]
    pub kit: KitArgs,
    /// The nominal Head -> camera_link pose (extrinsics YAML, parent: Head) [default: the kit's
    /// CAD mount, `cad pose --frame Head`].
    #[arg(long, value_name = "FILE")]
    pub nominal: Option<PathBuf>,
    /// Translation tolerance against the nominal, millimetres [default: the kit's calibration.tolerance_mm].
    #[arg(long, value_name = "MM")]
    pub tolerance_mm: Option<f64>,
    /// Rotation tolerance against the nominal, degrees [default: the kit's calibration.tolerance_deg].
    #[arg(long, value_name = "DEG")]
    pub tolerance_deg: Option<f64>,
    /// Single-view mode: the tag's known pose in base_link (YAML, parent: base_link, child: tag);
    /// the head need not move.
    #[arg(long, value_name = "FILE")]
    pub tag_in_base: Option<PathBuf>,
    /// Where to write extrinsics.yaml, head_to_camera.urdf.xacro and static_transform_publisher.txt.
    #[arg(long, default_value = "calibration", value_name = "DIR")]
    pub out: PathBuf,
    /// Exit 1 when the measured pose is off the nominal by more than the tolerances.
    #[arg(long)]
    pub check: bool,
    /// Half-width of the window around an image's stamp in which the head must be still, seconds.
    #[arg(long, default_value_t = 0.25, value_name = "S")]
    pub settle_window: f64,
    /// The most either head joint may move within that window, degrees.
    #[arg(long, default_value_t = 0.2, value_name = "DEG")]
    pub settle_deg: f64,
    /// Reject views where the tag is closer to face-on than this, degrees.
    #[arg(long, default_value_t = 15.0, value_name = "DEG")]
    pub min_tilt_deg: f64,
}

pub fn run(args: CalibrateArgs, settings: &Settings, out: &Output) -> Result<()> {
    if args.plan {
        let plan = solve::plan();
        out.record(&serde_json::json!({"plan": plan.iter().map(|(y, p)| serde_json::json!({"HeadYaw_deg": y, "HeadPitch_deg": p})).collect::<Vec<_>>()}));
        out.text("Head poses to take views at (degrees); keep the tag in view, wait for the head to settle:");
        for (k, (y, p)) in plan.iter().enumerate() {
            out.text(format!("{:>3}  HeadYaw {y:+6.1}  HeadPitch {p:+6.1}", k + 1));
        }
        return Ok(());
    }
    if args.views.is_none() && args.bag.is_none() && !args.ros {
        return Err(Error::usage("calibrate needs --views DIR, --bag FILE or --ros (or --plan)")
            .with_hint("see docs/calibration.md for the views folder and the live mode"));
    }
    let opts = options(&args)?;
    let mut measurer = Measurer::new(&args.tag_family, args.tag_id, opts).map_err(Error::usage)?;
    let topics = Topics::of(&args, settings)?;
    let collected = match (&args.views, &args.bag) {
        (Some(dir), _) => from_folder(dir, &args, &mut measurer)?,
        (None, Some(bag)) => from_bag(bag, &args, &topics, &mut measurer)?,
        (None, None) => calibrate_live::collect(&args, &topics, &mut measurer, out)?,
    };
    finish(&args, collected, &measurer, out)
}

/// The solve's options from the command line and the kit.
fn options(args: &CalibrateArgs) -> Result<Options> {
    let Some(tag_size) = args.tag_size else {
        return Err(Error::usage("calibrate needs --tag-size M, the edge of the tag's black square in metres")
            .with_hint("measure the printed tag with a ruler; a wrong size scales every distance"));
    };
    if !(tag_size > 0.0 && tag_size < 2.0) {
        return Err(Error::usage(format!("--tag-size {tag_size} is not a tag's size in metres (0 < size < 2)")));
    }
    let (kit, _) = args.kit.load()?;
    let tolerance_mm = args.tolerance_mm.unwrap_or(kit.calibration.tolerance_mm);
    let tolerance_deg = args.tolerance_deg.unwrap_or(kit.calibration.tolerance_deg);
    if !(tolerance_mm > 0.0 && tolerance_deg > 0.0) {
        return Err(Error::usage(format!(
            "the tolerances must be positive (got {tolerance_mm} mm, {tolerance_deg} deg)"
        ))
        .with_hint("set --tolerance-mm/--tolerance-deg or the kit's [calibration] tolerance_mm, tolerance_deg"));
    }
    let nominal = match &args.nominal {
        Some(p) => views::read_pose_file(p, "Head", "camera_link")?,
        None => crate::cad::camera_in_head(&kit),
    };
    let fixed_tag = match &args.tag_in_base {
        Some(p) => Some(views::read_pose_file(p, "base_link", "tag")?),
        None => None,
    };
    Ok(Options {
        tag_size_m: tag_size,
        tolerances: Tolerances { mm: tolerance_mm, deg: tolerance_deg },
        min_tilt_deg: args.min_tilt_deg,
        fixed_tag,
        nominal,
    })
}

pub(super) fn settling(args: &CalibrateArgs) -> Settling {
    Settling { window_s: args.settle_window, max_spread_rad: args.settle_deg.to_radians() }
}

/// The input topics: the flags, or the runtime's `[ros]` names resolved as `run` resolves
/// them (ROS_NAMESPACE applies to the relative ones).
pub(super) struct Topics {
    pub color: String,
    pub camera_info: String,
    pub depth: String,
    pub joints: String,
    pub names: RosNames,
}

impl Topics {
    fn of(args: &CalibrateArgs, settings: &Settings) -> Result<Self> {
        let r = &settings.ros;
        let names = RosNames::from_args(
            &[],
            std::env::var("ROS_NAMESPACE").ok().as_deref(),
            &format!("{}_calibrate", r.node_name),
        )?;
        let pick = |flag: &Option<String>, setting: &str| -> Result<String> {
            let name = flag.clone().unwrap_or_else(|| names.resolve(setting));
            if !crate::ros::names::is_legal(&name) {
                return Err(Error::usage(format!("{name:?} is not a legal ROS topic name")));
            }
            Ok(name)
        };
        Ok(Topics {
            color: pick(&args.color_topic, &r.color_topic)?,
            camera_info: pick(&args.info_topic, &r.color_info_topic)?,
            depth: pick(&args.depth_topic, &r.aligned_depth_topic)?,
            joints: pick(&args.joints_topic, &r.joint_states_topic)?,
            names,
        })
    }
}

/// The measured views of one source, and what was not used.
pub(super) struct Collected {
    /// The source, naming it in errors: a folder, a bag, the master's URI.
    pub label: PathBuf,
    pub intr: Intrinsics,
    pub used: Vec<Measured>,
    pub rejected: Vec<(String, String)>,
    /// The candidate views (images of a folder, settled frames of a bag, live views and poses).
    pub views: usize,
    /// The images looked at for a tag.
    pub images: usize,
}

fn read_image(p: &Path) -> Result<image::GrayImage> {
    Ok(image::open(p).map_err(|e| Error::input(p, format!("cannot read the image: {e}")))?.to_luma8())
}

fn from_folder(dir: &Path, args: &CalibrateArgs, m: &mut Measurer) -> Result<Collected> {
    let folder = ViewsFolder::open(dir)?;
    let intr = Intrinsics::load(&folder.camera_info)?;
    let views = folder.views.len();
    let mut c = Collected { label: dir.to_path_buf(), intr, used: Vec::new(), rejected: Vec::new(), views, images: 0 };
    for v in &folder.views {
        let joints = match views::settle(&folder.joints, v.stamp, settling(args)) {
            Ok(j) => j,
            Err(why) => {
                c.rejected.push((v.name.clone(), why));
                continue;
            }
        };
        let img = read_image(&v.color)?;
        let depth = v.depth.as_deref().map(read_depth).transpose()?;
        measure_into(&mut c, m, &v.name, joints, &img, depth.as_ref(), &v.color)?;
    }
    Ok(c)
}

fn from_bag(bag: &Path, args: &CalibrateArgs, topics: &Topics, m: &mut Measurer) -> Result<Collected> {
    let t = bag_views::BagTopics {
        color: topics.color.clone(),
        camera_info: topics.camera_info.clone(),
        depth: topics.depth.clone(),
        joints: topics.joints.clone(),
    };
    let b = bag_views::read(bag, &t, settling(args), args.min_interval)?;
    let views = b.frames.len();
    let (label, intr) = (bag.to_path_buf(), b.intrinsics);
    let mut c = Collected { label, intr, used: Vec::new(), rejected: Vec::new(), views, images: 0 };
    if b.unsettled > 0 {
        c.rejected.push((
            format!("{} colour frames", b.unsettled),
            "the head was moving (or no joint samples around them)".to_string(),
        ));
    }
    for f in b.frames {
        match views::settle(&b.joints, f.stamp, settling(args)) {
            Ok(joints) => measure_into(&mut c, m, &f.name, joints, &f.gray, f.depth.as_ref(), bag)?,
            Err(why) => c.rejected.push((f.name, why)),
        }
    }
    Ok(c)
}

/// Measures one offline view into `c`; an image of the wrong size is an error naming `path`.
fn measure_into(
    c: &mut Collected,
    m: &mut Measurer,
    name: &str,
    joints: crate::perception::head::HeadJoints,
    img: &image::GrayImage,
    depth: Option<&crate::calibrate::measure::DepthMm>,
    path: &Path,
) -> Result<()> {
    if let Some(why) = size_mismatch(img, &c.intr) {
        return Err(Error::input(path, format!("image {name}: {why}"))
            .with_hint("use the camera_info of the colour stream the images came from"));
    }
    c.images += 1;
    match m.measure(name, joints, img, depth, &c.intr) {
        Ok(v) => c.used.push(v),
        Err(why) => c.rejected.push((name.to_string(), why)),
    }
    Ok(())
}

/// Everything after the views are collected, the same for every source: the solve, the
/// depth check, the files, the report and `--check`.
fn finish(args: &CalibrateArgs, c: Collected, m: &Measurer, out: &Output) -> Result<()> {
    let (dir, intr, rejected, n_views) = (&c.label, c.intr, &c.rejected, c.views);
    let opts = m.options();
    let tag_size = opts.tag_size_m;
    if !m.seen_any_tag() && c.images > 0 {
        return Err(Error::input(dir, format!("no {} tag found in any of the {} images", m.family(), c.images))
            .with_hint(
                "check --tag-family, that the tag is in view, lit evenly and sharp, and printed with its white border",
            ));
    }
    let reasons = summarise_rejections(rejected);
    let report = solve::solve(&c.used, (intr.fx as f64, intr.fy as f64), opts).map_err(|d| {
        let mut msg = d.to_string();
        if !rejected.is_empty() {
            msg.push_str(&format!(" ({} of {n_views} views rejected: {reasons})", rejected.len()));
        }
        let hint = match d {
            observability::Degenerate::TooFewViews { .. } if !rejected.is_empty() => {
                "fix what rejected the views (above), or take more views; `calibrate --plan` prints a pose set"
                    .to_string()
            }
            _ => observability::HINT.to_string(),
        };
        Error::input(dir, msg).with_hint(hint)
    })?;
    if let Some(d) = &report.depth
        && !d.pass
    {
        return Err(Error::input(
            dir,
            format!(
                "depth check failed: the depth image puts the tag at {:.3} x the distance its pose gives ({:+.0} mm): with --tag-size {tag_size} the tag would have to be {:.4} m",
                d.ratio, d.error_mm, d.implied_tag_size_m
            ),
        )
        .with_hint(
            "measure the black square of the printed tag and pass it as --tag-size; if the size is right, the depth stream's scale is off (expected millimetres)",
        ));
    }

    // Outputs.
    std::fs::create_dir_all(&args.out).map_err(|e| Error::io(&args.out, e))?;
    let v = &report.verdict;
    let comment = vec![
        "Pose of camera_link in Pepper's Head frame, measured by `pepper-kit calibrate`".to_string(),
        format!(
            "from {} views of {} id {} ({} m); corner RMS {:.3} px; 1-sigma {:.2} mm / {:.3} deg",
            report.views_used,
            m.family(),
            m.tag_id().unwrap_or(0),
            tag_size,
            report.residuals.rms_px,
            max3(&report.sigma.translation_mm),
            max3(&report.sigma.rotation_deg)
        ),
        format!(
            "against the nominal: {:.1} mm, {:.2} deg ({})",
            v.translation_error_norm_mm,
            v.rotation_error_angle_deg,
            if v.pass { "within tolerance" } else { "OUT OF TOLERANCE" }
        ),
    ];
    let files = [
        (args.out.join("extrinsics.yaml"), output::extrinsics_yaml(&report.x, &comment)),
        (args.out.join("head_to_camera.urdf.xacro"), output::urdf_joint(&report.x)),
        (args.out.join("static_transform_publisher.txt"), output::static_transform_publisher(&report.x) + "\n"),
    ];
    for (path, text) in &files {
        write_text_atomic(path, text)?;
    }
    print_report(&report, rejected, m.tag_id(), &files.iter().map(|f| f.0.clone()).collect::<Vec<_>>(), out);
    if args.check && !v.pass {
        return Err(Error::CheckFailed(format!("the camera mount is out of tolerance: {}", v.findings.join("; "))));
    }
    Ok(())
}

fn max3(v: &[f64; 3]) -> f64 {
    v.iter().cloned().fold(0.0, f64::max)
}

fn read_depth(path: &Path) -> Result<ImageBuffer<Luma<u16>, Vec<u16>>> {
    let img = image::open(path).map_err(|e| Error::input(path, format!("cannot read the depth image: {e}")))?;
    match img {
        image::DynamicImage::ImageLuma16(d) => Ok(d),
        _ => Err(Error::input(path, "the depth image is not 16-bit grey")
            .with_hint("depth/NNNNNN.png must be 16-bit single channel, millimetres (the aligned depth stream)")),
    }
}

/// "5 no tag found, 2 the head was moving" (the reasons' first words, counted).
fn summarise_rejections(rejected: &[(String, String)]) -> String {
    let mut counts: Vec<(String, usize)> = Vec::new();
    for (_, why) in rejected {
        let key = why.split(':').next().unwrap_or(why).to_string();
        match counts.iter_mut().find(|(k, _)| *k == key) {
            Some((_, n)) => *n += 1,
            None => counts.push((key, 1)),
        }
    }
    counts.iter().map(|(k, n)| format!("{n} x {k}")).collect::<Vec<_>>().join(", ")
}

fn print_report(r: &Report, rejected: &[(String, String)], tag_id: Option<usize>, files: &[PathBuf], out: &Output) {
    let mut json = serde_json::to_value(r).expect("report serialises");
    json["tag_id"] = serde_json::json!(tag_id);
    json["rejected"] = serde_json::json!(
        rejected.iter().map(|(n, w)| serde_json::json!({"view": n, "reason": w})).collect::<Vec<_>>()
    );
    json["files"] = serde_json::json!(files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>());
    json["static_transform_publisher"] = serde_json::json!(output::static_transform_publisher(&r.x));
    out.record(&json);
    let e = &r.estimate;
    let v = &r.verdict;
    let mut t = format!(
        "{} calibration from {} views ({} rejected)\n\
         camera_link in Head: xyz [{:.4}, {:.4}, {:.4}] m, rpy [{:.3}, {:.3}, {:.3}] deg\n\
         1-sigma: [{:.2}, {:.2}, {:.2}] mm, [{:.3}, {:.3}, {:.3}] deg (predicted from the views' geometry at {} px: [{:.2}, {:.2}, {:.2}] mm)\n\
         residuals: {:.3} px RMS (worst view {:.3} px); per-view spread {:.2} mm / {:.3} deg RMS, {:.2} mm / {:.3} deg max\n",
        r.mode,
        r.views_used,
        rejected.len(),
        e.translation_m[0],
        e.translation_m[1],
        e.translation_m[2],
        e.rpy_deg[0],
        e.rpy_deg[1],
        e.rpy_deg[2],
        r.sigma.translation_mm[0],
        r.sigma.translation_mm[1],
        r.sigma.translation_mm[2],
        r.sigma.rotation_deg[0],
        r.sigma.rotation_deg[1],
        r.sigma.rotation_deg[2],
        observability::ASSUMED_CORNER_NOISE_PX,
        r.predicted_sigma.translation_mm[0],
        r.predicted_sigma.translation_mm[1],
        r.predicted_sigma.translation_mm[2],
        r.residuals.rms_px,
        r.residuals.max_view_rms_px,
        r.residuals.spread_rms_mm,
        r.residuals.spread_rms_deg,
        r.residuals.spread_max_mm,
        r.residuals.spread_max_deg,
    );
    if let Some(c) = &r.closed_forms {
        t.push_str(&format!(
            "closed forms: Park-Martin and Tsai-Lenz differ by {:.2} mm / {:.3} deg{}\n",
            c.difference_mm,
            c.difference_deg,
            if c.disagree {
                "  WARNING: they disagree; check the views (flipped tag poses, unsettled head)"
            } else {
                ""
            }
        ));
    }
    match &r.depth {
        Some(d) => t.push_str(&format!(
            "depth check: {} views, depth/pose distance {:.4} ({:+.1} mm), plane RMS {:.1} mm: {}\n",
            d.views,
            d.ratio,
            d.error_mm,
            d.median_plane_rms_mm,
            if d.pass { "ok" } else { "FAILED" }
        )),
        None => t.push_str("depth check: skipped (no depth images)\n"),
    }
    t.push_str(&format!(
        "against the nominal: {:.1} mm [{:+.1}, {:+.1}, {:+.1}], {:.2} deg [roll {:+.2}, pitch {:+.2}, yaw {:+.2}] (tolerance {} mm, {} deg): {}\n",
        v.translation_error_norm_mm,
        v.translation_error_mm[0],
        v.translation_error_mm[1],
        v.translation_error_mm[2],
        v.rotation_error_angle_deg,
        v.rotation_error_deg[0],
        v.rotation_error_deg[1],
        v.rotation_error_deg[2],
        v.tolerance_mm,
        v.tolerance_deg,
        if v.pass { "PASS" } else { "FAIL" }
    ));
    for f in &v.findings {
        t.push_str(&format!("  - {f}\n"));
    }
    for (n, w) in rejected {
        t.push_str(&format!("rejected {n}: {w}\n"));
    }
    for f in files {
        t.push_str(&format!("wrote {}\n", f.display()));
    }
    t.push_str(&output::static_transform_publisher(&r.x));
    out.text(t);
}
