//! `pepper-kit calibrate`: the head camera's pose in Pepper's `Head` frame from a static
//! AprilTag seen while the head moves (see docs/calibration.md and [`crate::calibrate`]).
//! Offline from a views folder (`--views DIR`) or a bag (`--bag FILE`); `--plan` prints the
//! head poses to take.

use std::path::{Path, PathBuf};

use clap::Args;
use image::{ImageBuffer, Luma};

use super::Output;
use super::kit_cmd::KitArgs;
use super::output::write_text_atomic;
use crate::calibrate::detect::TagDetector;
use crate::calibrate::observability;
use crate::calibrate::solve::{self, Measured, Options, Report};
use crate::calibrate::verdict::Tolerances;
use crate::calibrate::views::{self, Settling, ViewsFolder};
use crate::calibrate::{bag_views, depth_check, output};
use crate::error::{Error, Result};
use crate::perception::camera::Intrinsics;

#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// A views folder: camera_info.yaml, color/NNNNNN.png, optional depth/NNNNNN.png (mm),
    /// stamps.txt and joints.csv (see docs/calibration.md).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["bag", "ros"])]
    pub views: Option<PathBuf>,
    /// A recorded ROS1 bag: colour, its camera_info, /joint_states, optionally aligned depth.
    #[arg(long, value_name = "FILE", conflicts_with = "ros")]
    pub bag: Option<PathBuf>,
    /// The bag's colour topic.
    #[arg(long, default_value = "/camera/color/image_raw", value_name = "TOPIC")]
    pub color_topic: String,
    /// The bag's colour camera_info topic.
    #[arg(long, default_value = "/camera/color/camera_info", value_name = "TOPIC")]
    pub info_topic: String,
    /// The bag's aligned depth topic (16UC1, mm; optional in the bag).
    #[arg(long, default_value = "/camera/aligned_depth_to_color/image_raw", value_name = "TOPIC")]
    pub depth_topic: String,
    /// The bag's joint states topic.
    #[arg(long, default_value = "/joint_states", value_name = "TOPIC")]
    pub joints_topic: String,
    /// From a bag, keep at most one settled frame per this many seconds.
    #[arg(long, default_value_t = 0.5, value_name = "S")]
    pub min_interval: f64,
    /// Live over ROS, driving the head. Not implemented yet.
    #[arg(long)]
    pub ros: bool,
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

pub fn run(args: CalibrateArgs, out: &Output) -> Result<()> {
    if args.plan {
        let plan = solve::plan();
        out.record(&serde_json::json!({"plan": plan.iter().map(|(y, p)| serde_json::json!({"HeadYaw_deg": y, "HeadPitch_deg": p})).collect::<Vec<_>>()}));
        out.text("Head poses to take views at (degrees); keep the tag in view, wait for the head to settle:");
        for (k, (y, p)) in plan.iter().enumerate() {
            out.text(format!("{:>3}  HeadYaw {y:+6.1}  HeadPitch {p:+6.1}", k + 1));
        }
        return Ok(());
    }
    if args.ros {
        return Err(Error::usage("calibrate --ros (live) is not implemented yet")
            .with_hint("record the views (colour, camera_info, /joint_states) and run calibrate --views DIR"));
    }
    if args.views.is_none() && args.bag.is_none() {
        return Err(Error::usage("calibrate needs --views DIR or --bag FILE (or --plan)")
            .with_hint("see docs/calibration.md for the views folder"));
    }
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
    let opts = Options {
        tag_size_m: tag_size,
        tolerances: Tolerances { mm: tolerance_mm, deg: tolerance_deg },
        min_tilt_deg: args.min_tilt_deg,
        fixed_tag,
        nominal,
    };
    let settling = Settling { window_s: args.settle_window, max_spread_rad: args.settle_deg.to_radians() };
    let mut rejected: Vec<(String, String)> = Vec::new();
    let input = match (&args.views, &args.bag) {
        (Some(dir), _) => {
            let folder = ViewsFolder::open(dir)?;
            let intr = Intrinsics::load(&folder.camera_info)?;
            let views = folder
                .views
                .iter()
                .map(|v| InView {
                    name: v.name.clone(),
                    stamp: v.stamp,
                    color: Img::File(v.color.clone()),
                    depth: v.depth.clone().map(Depth::File),
                })
                .collect();
            Input { label: dir.clone(), intr, joints: folder.joints, views }
        }
        (None, Some(bag)) => {
            let topics = bag_views::BagTopics {
                color: args.color_topic.clone(),
                camera_info: args.info_topic.clone(),
                depth: args.depth_topic.clone(),
                joints: args.joints_topic.clone(),
            };
            let b = bag_views::read(bag, &topics, settling, args.min_interval)?;
            if b.unsettled > 0 {
                rejected.push((
                    format!("{} colour frames", b.unsettled),
                    "the head was moving (or no joint samples around them)".to_string(),
                ));
            }
            let views = b
                .frames
                .into_iter()
                .map(|f| InView {
                    name: f.name,
                    stamp: f.stamp,
                    color: Img::Mem(f.gray),
                    depth: f.depth.map(Depth::Mem),
                })
                .collect();
            Input { label: bag.clone(), intr: b.intrinsics, joints: b.joints, views }
        }
        (None, None) => unreachable!("checked above"),
    };
    let (dir, intr) = (input.label.clone(), input.intr);
    let mut detector = TagDetector::new(&args.tag_family).map_err(|e| {
        Error::usage(e).with_hint(format!("--tag-family is one of {}", crate::calibrate::detect::FAMILIES.join(", ")))
    })?;

    let mut tag_id = args.tag_id;
    let mut used: Vec<Measured> = Vec::new();
    let mut seen_any_tag = false;
    let mut seen_ids = std::collections::BTreeSet::new();
    let n_views = input.views.len();
    for v in input.views {
        let joints = match views::settle(&input.joints, v.stamp, settling) {
            Ok(j) => j,
            Err(why) => {
                rejected.push((v.name.clone(), why));
                continue;
            }
        };
        let (img, img_path) = match v.color {
            Img::File(p) => {
                (image::open(&p).map_err(|e| Error::input(&p, format!("cannot read the image: {e}")))?.to_luma8(), p)
            }
            Img::Mem(g) => (g, dir.clone()),
        };
        if img.dimensions() != (intr.width, intr.height) {
            return Err(Error::input(
                &img_path,
                format!(
                    "image {}: {}x{} but camera_info says {}x{}",
                    v.name,
                    img.width(),
                    img.height(),
                    intr.width,
                    intr.height
                ),
            )
            .with_hint("use the camera_info of the colour stream the images came from"));
        }
        let dets = detector.detect(&img);
        seen_any_tag |= !dets.is_empty();
        seen_ids.extend(dets.iter().map(|d| d.id));
        let want = *tag_id.get_or_insert_with(|| dets.first().map(|d| d.id).unwrap_or(usize::MAX));
        if want == usize::MAX {
            tag_id = None;
        }
        let Some(det) = dets.iter().find(|d| d.id == want) else {
            rejected.push((v.name.clone(), format!("no {} tag{} found", args.tag_family, id_text(tag_id))));
            continue;
        };
        let mut m = match solve::measure_view(&v.name, joints, det, &intr, &opts) {
            Ok(m) => m,
            Err(why) => {
                rejected.push((v.name.clone(), why));
                continue;
            }
        };
        if let Some(d) = v.depth {
            let depth = match d {
                Depth::File(p) => read_depth(&p)?,
                Depth::Mem(d) => d,
            };
            m.depth_points = Some(depth_check::points_in_quad(&depth, &intr, &m.corners_px, 0.8, 0.001));
        }
        used.push(m);
    }
    if !seen_any_tag {
        return Err(Error::input(&dir, format!("no {} tag found in any of the {} images", args.tag_family, n_views))
            .with_hint(
                "check --tag-family, that the tag is in view, lit evenly and sharp, and printed with its white border",
            ));
    }
    let reasons = summarise_rejections(&rejected);
    let report = solve::solve(&used, (intr.fx as f64, intr.fy as f64), &opts).map_err(|d| {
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
        Error::input(&dir, msg).with_hint(hint)
    })?;
    if let Some(d) = &report.depth
        && !d.pass
    {
        return Err(Error::input(
            &dir,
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
            args.tag_family,
            tag_id.unwrap_or(0),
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
    print_report(&report, &rejected, tag_id, &files.iter().map(|f| f.0.clone()).collect::<Vec<_>>(), out);
    if args.check && !v.pass {
        return Err(Error::CheckFailed(format!("the camera mount is out of tolerance: {}", v.findings.join("; "))));
    }
    Ok(())
}

enum Img {
    File(PathBuf),
    Mem(image::GrayImage),
}

enum Depth {
    File(PathBuf),
    Mem(ImageBuffer<Luma<u16>, Vec<u16>>),
}

struct InView {
    name: String,
    stamp: f64,
    color: Img,
    depth: Option<Depth>,
}

/// The views of a folder or a bag, before detection.
struct Input {
    label: PathBuf,
    intr: Intrinsics,
    joints: Vec<views::JointSample>,
    views: Vec<InView>,
}

fn id_text(id: Option<usize>) -> String {
    id.map(|i| format!(" with id {i}")).unwrap_or_default()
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
