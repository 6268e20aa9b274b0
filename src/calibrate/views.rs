//! The offline views folder (`calibrate --views DIR`): a frame folder as `perceive --frames`
//! reads it ([`crate::recording`]) plus the head's joint log.
//!
//! ```text
//! DIR/camera_info.yaml     the colour stream's camera_info (ROS YAML)
//! DIR/color/NNNNNN.png     colour (or grey) images, .png or .jpg
//! DIR/depth/NNNNNN.png     optional: 16-bit depth aligned to colour, millimetres
//! DIR/stamps.txt           NNNNNN SECONDS, the image stamps (required)
//! DIR/joints.csv           the joint log: header `stamp,HeadYaw,HeadPitch`, then one line per
//!                          /joint_states sample (seconds, radians), in any order
//! ```
//!
//! A view is used only when the head had settled: [`settle`] wants joint samples on both sides
//! of the image stamp within the settling window, all within a small spread.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::perception::head::HeadJoints;

/// One image of the folder.
#[derive(Clone, Debug)]
pub struct ViewFile {
    pub name: String,
    pub stamp: f64,
    pub color: PathBuf,
    pub depth: Option<PathBuf>,
}

/// One joint sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointSample {
    pub stamp: f64,
    pub joints: HeadJoints,
}

/// How steady the head must be around an image's stamp.
#[derive(Clone, Copy, Debug)]
pub struct Settling {
    /// Half-width of the window around the stamp, seconds.
    pub window_s: f64,
    /// Largest spread (max - min) of either joint in the window, radians.
    pub max_spread_rad: f64,
}

impl Default for Settling {
    fn default() -> Self {
        Settling { window_s: 0.25, max_spread_rad: 0.2f64.to_radians() }
    }
}

/// The head angles at `stamp` (the mean of the window), or why the view is not settled.
pub fn settle(samples: &[JointSample], stamp: f64, s: Settling) -> std::result::Result<HeadJoints, String> {
    let win: Vec<&JointSample> = samples.iter().filter(|j| (j.stamp - stamp).abs() <= s.window_s).collect();
    let before = win.iter().any(|j| j.stamp <= stamp);
    let after = win.iter().any(|j| j.stamp >= stamp);
    if !(before && after) {
        return Err(format!(
            "no joint samples on both sides of the image stamp {stamp:.3} s within {:.2} s: the joint log does not cover this image",
            s.window_s
        ));
    }
    let spread = |f: fn(&HeadJoints) -> f64| {
        let (lo, hi) = win.iter().map(|j| f(&j.joints)).fold((f64::MAX, f64::MIN), |(l, h), v| (l.min(v), h.max(v)));
        hi - lo
    };
    let (sy, sp) = (spread(|j| j.yaw), spread(|j| j.pitch));
    if sy > s.max_spread_rad || sp > s.max_spread_rad {
        return Err(format!(
            "the head was moving: HeadYaw moved {:.2} deg and HeadPitch {:.2} deg within {:.2} s of the image (at most {:.2} deg allowed)",
            sy.to_degrees(),
            sp.to_degrees(),
            s.window_s,
            s.max_spread_rad.to_degrees()
        ));
    }
    let n = win.len() as f64;
    Ok(HeadJoints {
        yaw: win.iter().map(|j| j.joints.yaw).sum::<f64>() / n,
        pitch: win.iter().map(|j| j.joints.pitch).sum::<f64>() / n,
    })
}

/// Parses a joints CSV (`stamp,HeadYaw,HeadPitch`; columns found by the header's names).
pub fn parse_joints_csv(text: &str, path: &Path) -> Result<Vec<JointSample>> {
    let hint = "joints.csv starts with the header `stamp,HeadYaw,HeadPitch`, then one /joint_states sample per line (seconds, radians)";
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let Some((_, header)) = lines.next() else {
        return Err(Error::input(path, "empty joint log").with_hint(hint));
    };
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let col = |name: &str| {
        cols.iter()
            .position(|c| *c == name)
            .ok_or_else(|| Error::input(path, format!("no column '{name}' in the header '{header}'")).with_hint(hint))
    };
    let (cs, cy, cp) = (col("stamp")?, col("HeadYaw")?, col("HeadPitch")?);
    let mut out = Vec::new();
    for (n, line) in lines {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let get = |c: usize, what: &str| -> Result<f64> {
            f.get(c).and_then(|v| v.parse::<f64>().ok()).filter(|v| v.is_finite()).ok_or_else(|| {
                Error::input(path, format!("line {}: {what} is missing or not a number", n + 1)).with_hint(hint)
            })
        };
        out.push(JointSample {
            stamp: get(cs, "stamp")?,
            joints: HeadJoints { yaw: get(cy, "HeadYaw")?, pitch: get(cp, "HeadPitch")? },
        });
    }
    if out.is_empty() {
        return Err(Error::input(path, "the joint log has a header but no samples").with_hint(hint));
    }
    Ok(out)
}

/// The views folder, listed.
pub struct ViewsFolder {
    pub dir: PathBuf,
    pub camera_info: PathBuf,
    pub views: Vec<ViewFile>,
    pub joints: Vec<JointSample>,
}

impl ViewsFolder {
    pub fn open(dir: &Path) -> Result<Self> {
        let hint = "--views takes a folder with camera_info.yaml, color/NNNNNN.png, stamps.txt and joints.csv (see docs/calibration.md)";
        if !dir.is_dir() {
            return Err(Error::input(dir, "not a folder").with_hint(hint));
        }
        for f in ["camera_info.yaml", "stamps.txt", "joints.csv"] {
            if !dir.join(f).is_file() {
                return Err(Error::input(dir.join(f), "missing").with_hint(hint));
            }
        }
        let color = crate::recording::stem_files(&dir.join("color"), &["png", "jpg", "jpeg"])?;
        if color.is_empty() {
            return Err(Error::input(dir.join("color"), "no colour images (NNNNNN.png or .jpg)").with_hint(hint));
        }
        let depth = crate::recording::stem_files(&dir.join("depth"), &["png"])?;
        let stamps = crate::recording::read_stamps(&dir.join("stamps.txt"))?;
        let jpath = dir.join("joints.csv");
        let text = std::fs::read_to_string(&jpath).map_err(|e| Error::io(&jpath, e))?;
        let joints = parse_joints_csv(&text, &jpath)?;
        let mut names: Vec<&String> = color.keys().collect();
        names.sort();
        let mut views = Vec::new();
        for name in names {
            let stamp = *stamps.get(name).ok_or_else(|| {
                Error::input(dir.join("stamps.txt"), format!("no stamp for image {name}"))
                    .with_hint("every colour image needs its `NNNNNN SECONDS` line")
            })?;
            views.push(ViewFile {
                name: name.clone(),
                stamp,
                color: color[name].clone(),
                depth: depth.get(name).cloned(),
            });
        }
        Ok(ViewsFolder { dir: dir.to_path_buf(), camera_info: dir.join("camera_info.yaml"), views, joints })
    }
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct PoseFile {
    parent: String,
    child: String,
    translation: [f64; 3],
    #[serde(default)]
    rotation_rpy_deg: Option<[f64; 3]>,
    #[serde(default)]
    quaternion_wxyz: Option<[f64; 4]>,
}

/// Reads a pose in the extrinsics YAML format ([`crate::perception::frames`]: `parent`,
/// `child`, `translation` metres, `rotation_rpy_deg` or `quaternion_wxyz`), in f64, requiring
/// the given frame names (`--nominal`: Head / camera_link; `--tag-in-base`: base_link / tag).
pub fn read_pose_file(path: &Path, parent: &str, child: &str) -> Result<nalgebra::Isometry3<f64>> {
    use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
    let hint = format!(
        "expected YAML: parent: {parent}, child: {child}, translation: [x, y, z] (metres) and rotation_rpy_deg: [r, p, y] or quaternion_wxyz: [w, x, y, z]"
    );
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let f: PoseFile = serde_yaml_ng::from_str(&text)
        .map_err(|e| Error::input(path, format!("malformed pose file: {e}")).with_hint(hint.clone()))?;
    if f.parent != parent || f.child != child {
        return Err(Error::input(
            path,
            format!("the pose is {} -> {}, expected {parent} -> {child}", f.parent, f.child),
        )
        .with_hint(hint));
    }
    let rotation = match (f.rotation_rpy_deg, f.quaternion_wxyz) {
        (Some([r, p, y]), None) => UnitQuaternion::from_euler_angles(r.to_radians(), p.to_radians(), y.to_radians()),
        (None, Some([w, x, y, z])) => {
            let q = Quaternion::new(w, x, y, z);
            if (q.norm() - 1.0).abs() > 1e-3 {
                return Err(Error::input(path, format!("quaternion_wxyz has norm {:.4}, expected 1", q.norm())));
            }
            UnitQuaternion::from_quaternion(q)
        }
        _ => return Err(Error::input(path, "give exactly one of rotation_rpy_deg and quaternion_wxyz").with_hint(hint)),
    };
    if f.translation.iter().any(|v| !v.is_finite()) {
        return Err(Error::input(path, "translation must be finite"));
    }
    let [x, y, z] = f.translation;
    Ok(Isometry3::from_parts(Translation3::new(x, y, z), rotation))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(stamp: f64, yaw: f64) -> JointSample {
        JointSample { stamp, joints: HeadJoints { yaw, pitch: 0.1 } }
    }

    #[test]
    fn settling_needs_steady_samples_around_the_stamp() {
        let st = Settling::default();
        let steady: Vec<_> = (0..10).map(|k| s(k as f64 * 0.066, 0.3 + 1e-4 * (k % 2) as f64)).collect();
        let j = settle(&steady, 0.3, st).unwrap();
        assert!((j.yaw - 0.30005).abs() < 1e-4 && (j.pitch - 0.1).abs() < 1e-12);
        let moving: Vec<_> = (0..10).map(|k| s(k as f64 * 0.066, 0.3 + 0.02 * k as f64)).collect();
        assert!(settle(&moving, 0.3, st).unwrap_err().contains("moving"));
        assert!(settle(&steady, 5.0, st).unwrap_err().contains("both sides"));
    }

    #[test]
    fn the_joint_log_is_parsed_by_header_names() {
        let p = Path::new("joints.csv");
        let j = parse_joints_csv("HeadPitch,stamp,HeadYaw\n0.1,2.5,-0.3\n", p).unwrap();
        assert_eq!(j[0], JointSample { stamp: 2.5, joints: HeadJoints { yaw: -0.3, pitch: 0.1 } });
        let e = parse_joints_csv("stamp,HeadYaw\n1,2\n", p).unwrap_err().to_string();
        assert!(e.contains("joints.csv") && e.contains("HeadPitch"), "{e}");
        let e = parse_joints_csv("stamp,HeadYaw,HeadPitch\n1,x,2\n", p).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("HeadYaw"), "{e}");
    }
}
