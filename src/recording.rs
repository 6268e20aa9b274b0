//! Offline inputs for `perceive`: a frame folder and recorded detections.
//!
//! A frame folder holds `camera_info.yaml`, `depth/NNNNNN.png` (16-bit, aligned to colour) or
//! `depth/NNNNNN.pfm` (float metres), and, when the network is to run, `color/NNNNNN.jpg` or
//! `.png`. Frame stamps come from an optional `stamps.txt` (`NNNNNN SECONDS` per line), else
//! from the frame rate. Recorded detections are JSON lines, the `detect --json` schema plus
//! `"frame": "NNNNNN"` and `"stamp": seconds`, one line per frame.
//!
//! A folder may also hold the head's joint angles while it was recorded, `joints.csv`
//! (`stamp,HeadYaw,HeadPitch`, seconds on the stamps' clock and radians, any rate; read by
//! [`crate::perception::joints::read_joints_csv`]): with a calibration in `Head`, each frame's
//! camera pose in `base_link` follows them.
//!
//! Colour images and detection records must have camera_info's size: keypoints are
//! deprojected with its intrinsics, so another size is refused naming the frame and both sizes.

use std::collections::HashMap;
use std::io::BufRead;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::perception::Person2D;
use crate::perception::camera::Intrinsics;

/// One frame of a folder.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameEntry {
    pub name: String,
    pub depth: PathBuf,
    pub color: Option<PathBuf>,
    pub stamp: f64,
}

/// A frame folder, listed and checked.
#[derive(Clone, Debug)]
pub struct FrameFolder {
    pub dir: PathBuf,
    pub intrinsics: Intrinsics,
    pub frames: Vec<FrameEntry>,
    /// The folder's joints file, if it has one.
    pub joints: Option<PathBuf>,
}

/// One line of a detections file (and of `detect --json`, which has no frame or stamp).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectionRecord {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stamp: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image: Option<String>,
    pub width: u32,
    pub height: u32,
    pub people: Vec<Person2D>,
}

/// The files of `dir` with one of `exts`, by stem.
pub fn stem_files(dir: &Path, exts: &[&str]) -> Result<HashMap<String, PathBuf>> {
    let mut out = HashMap::new();
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(out),
        Err(e) => return Err(Error::io(dir, e)),
    };
    for entry in entries {
        let path = entry.map_err(|e| Error::io(dir, e))?.path();
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        if let (Some(stem), Some(ext)) = (path.file_stem().and_then(|s| s.to_str()), ext)
            && exts.contains(&ext.as_str())
        {
            out.insert(stem.to_string(), path.clone());
        }
    }
    Ok(out)
}

/// Reads a `stamps.txt` (`NNNNNN SECONDS` per line, `#` comments).
pub fn read_stamps(path: &Path) -> Result<HashMap<String, f64>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut out = HashMap::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut parts = line.split_whitespace();
        let (Some(name), Some(stamp), None) = (parts.next(), parts.next(), parts.next()) else {
            return Err(Error::input(path, format!("line {}: expected `FRAME SECONDS`", n + 1)));
        };
        let stamp: f64 = stamp
            .parse()
            .ok()
            .filter(|s: &f64| s.is_finite())
            .ok_or_else(|| Error::input(path, format!("line {}: '{stamp}' is not a time in seconds", n + 1)))?;
        out.insert(name.to_string(), stamp);
    }
    Ok(out)
}

impl FrameFolder {
    /// Opens a frame folder; `fps` sets the stamps when there is no `stamps.txt`.
    pub fn open(dir: &Path, fps: f64) -> Result<Self> {
        if !dir.is_dir() {
            return Err(
                Error::input(dir, "not a folder").with_hint("--frames takes a folder with camera_info.yaml and depth/")
            );
        }
        let intrinsics = Intrinsics::load(&dir.join("camera_info.yaml"))?;
        let depth = stem_files(&dir.join("depth"), &["png", "pfm"])?;
        let color = stem_files(&dir.join("color"), &["jpg", "jpeg", "png"])?;
        if depth.is_empty() {
            return Err(Error::input(dir.join("depth"), "no depth frames (NNNNNN.png or NNNNNN.pfm)"));
        }
        let stamps_path = dir.join("stamps.txt");
        let stamps = if stamps_path.is_file() { read_stamps(&stamps_path)? } else { HashMap::new() };
        let mut names: Vec<&String> = depth.keys().collect();
        names.sort();
        let frames = names
            .iter()
            .enumerate()
            .map(|(i, name)| FrameEntry {
                name: name.to_string(),
                depth: depth[*name].clone(),
                color: color.get(*name).cloned(),
                stamp: stamps.get(*name).copied().unwrap_or(i as f64 / fps),
            })
            .collect();
        let joints = Some(dir.join(crate::perception::joints::JOINTS_FILE)).filter(|p| p.is_file());
        Ok(FrameFolder { dir: dir.to_path_buf(), intrinsics, frames, joints })
    }

    /// The frame called `name`.
    pub fn get(&self, name: &str) -> Option<&FrameEntry> {
        self.frames.iter().find(|f| f.name == name)
    }

    fn camera_info_size(&self) -> (u32, u32) {
        (self.intrinsics.width, self.intrinsics.height)
    }

    /// Refuses frame `entry`'s colour image when its `(width, height)` is not camera_info's.
    pub fn check_colour_size(&self, entry: &FrameEntry, size: (u32, u32)) -> Result<()> {
        let ((w, h), (cw, ch)) = (size, self.camera_info_size());
        if (w, h) == (cw, ch) {
            return Ok(());
        }
        let path = entry.color.as_deref().unwrap_or(&self.dir);
        Err(Error::input(
            path,
            format!("frame {}: the colour image is {w}x{h} but camera_info.yaml says {cw}x{ch}", entry.name),
        )
        .with_hint("use the camera_info of the stream the images came from (the same resolution), or record again"))
    }

    /// Refuses a recorded detections line (of file `path`) made on an image of another size
    /// than camera_info's.
    pub fn check_detections_size(&self, path: &Path, record: &DetectionRecord) -> Result<()> {
        let ((w, h), (cw, ch)) = ((record.width, record.height), self.camera_info_size());
        if (w, h) == (cw, ch) {
            return Ok(());
        }
        let frame = record.frame.as_deref().unwrap_or("?");
        Err(Error::input(
            path,
            format!(
                "frame {frame}: the detections were made on a {w}x{h} image but {} says {cw}x{ch}",
                self.dir.join("camera_info.yaml").display()
            ),
        )
        .with_hint(
            "use the camera_info of the stream the images came from, or run detect again on this recording's colour frames",
        ))
    }
}

/// Reads a detections JSON-lines file; every line must name its frame.
pub fn read_detections(path: &Path) -> Result<Vec<DetectionRecord>> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut out = Vec::new();
    for (n, line) in std::io::BufReader::new(file).lines().enumerate() {
        let line = line.map_err(|e| Error::io(path, e))?;
        if line.trim().is_empty() {
            continue;
        }
        let record: DetectionRecord = serde_json::from_str(&line).map_err(|e| {
            Error::input(path, format!("line {}: {e}", n + 1))
                .with_hint("each line is a `detect --json` object with \"frame\" and \"stamp\" added")
        })?;
        if record.frame.is_none() {
            return Err(Error::input(path, format!("line {}: no \"frame\" field", n + 1)));
        }
        out.push(record);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detections_lines_are_checked() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.jsonl");
        let kp = vec![[1.0, 2.0, 0.9]; 17];
        let good = serde_json::json!({"frame": "000001", "stamp": 0.5, "width": 10, "height": 10,
            "people": [{"bbox": [0, 0, 5, 5], "score": 0.9, "keypoints": kp}]});
        std::fs::write(&path, format!("{good}\n\n")).unwrap();
        let r = read_detections(&path).unwrap();
        assert_eq!(r.len(), 1);
        assert_eq!(r[0].people[0].keypoints[3], [1.0, 2.0, 0.9]);
        std::fs::write(&path, format!("{good}\n{{\"frame\": \"2\", \"width\": 1}}\n")).unwrap();
        let e = read_detections(&path).unwrap_err().to_string();
        assert!(e.contains("d.jsonl") && e.contains("line 2"), "{e}");
        let short = serde_json::json!({"frame": "1", "width": 10, "height": 10,
            "people": [{"bbox": [0, 0, 5, 5], "score": 0.9, "keypoints": vec![[1.0, 2.0, 0.9]; 16]}]});
        std::fs::write(&path, format!("{short}\n")).unwrap();
        assert!(read_detections(&path).unwrap_err().to_string().contains("17"));
        // A keypoint outside the image is null, and reads back as missing (score 0).
        let mut kp = vec![serde_json::json!([1.0, 2.0, 0.9]); 17];
        kp[4] = serde_json::Value::Null;
        let nulls = serde_json::json!({"frame": "1", "width": 10, "height": 10,
            "people": [{"bbox": [0, 0, 5, 5], "score": 0.9, "keypoints": kp}]});
        std::fs::write(&path, format!("{nulls}\n")).unwrap();
        let r = read_detections(&path).unwrap();
        assert_eq!(r[0].people[0].keypoints[4], crate::perception::keypoints::MISSING);
        assert_eq!(r[0].people[0].keypoints[5], [1.0, 2.0, 0.9]);
        let line = serde_json::to_value(&r[0]).unwrap();
        assert!(line["people"][0]["keypoints"][4].is_null(), "{line}");
    }

    #[test]
    fn sizes_other_than_camera_info_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(dir.path().join("depth")).unwrap();
        std::fs::write(dir.path().join("depth/000001.pfm"), b"").unwrap();
        std::fs::write(
            dir.path().join("camera_info.yaml"),
            "width: 640\nheight: 360\nK: [500, 0, 320, 0, 500, 180, 0, 0, 1]\n",
        )
        .unwrap();
        let folder = FrameFolder::open(dir.path(), 30.0).unwrap();
        let entry = &folder.frames[0];
        folder.check_colour_size(entry, (640, 360)).unwrap();
        let e = folder.check_colour_size(entry, (1280, 720)).unwrap_err();
        let text = e.to_string();
        assert!(text.contains("frame 000001") && text.contains("1280x720") && text.contains("640x360"), "{text}");
        assert!(e.hint().unwrap().contains("camera_info of the stream"));
        let mut record = DetectionRecord {
            frame: Some("000001".into()),
            stamp: None,
            image: None,
            width: 640,
            height: 360,
            people: vec![],
        };
        let path = dir.path().join("d.jsonl");
        folder.check_detections_size(&path, &record).unwrap();
        record.height = 480;
        let e = folder.check_detections_size(&path, &record).unwrap_err();
        let text = e.to_string();
        assert!(text.contains("d.jsonl") && text.contains("frame 000001") && text.contains("640x480"), "{text}");
        assert!(text.contains("640x360") && e.exit_code() == 2, "{text}");
    }

    #[test]
    fn stamps_file_is_parsed_strictly() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("stamps.txt");
        std::fs::write(&path, "# frame seconds\n000001 10.5\n000002 10.533\n").unwrap();
        let s = read_stamps(&path).unwrap();
        assert_eq!(s["000002"], 10.533);
        std::fs::write(&path, "000001 soon\n").unwrap();
        assert!(read_stamps(&path).unwrap_err().to_string().contains("line 1"));
    }
}
