//! Writing a views folder (`calibrate --ros --save-views DIR`) in the layout `--views` reads
//! ([`super::views`]), so that a live session can be solved again offline: `camera_info.yaml`
//! from the camera_info message (camera_calibration_parsers' layout), the grey images the
//! detector saw as PNG (lossless, so the detections are the same), the aligned depth images
//! (16-bit PNG, millimetres) when there were any, `stamps.txt`, and the joint
//! samples around each view in `joints.csv` (numbers written to round-trip exactly, so the
//! settled head angles are the same).

use std::path::Path;

use super::live::LiveView;
use crate::error::{Error, Result};
use crate::ros::msgs::sensor_msgs::CameraInfo;

fn matrix(rows: usize, cols: usize, data: &[f64]) -> String {
    let v: Vec<String> = data.iter().map(|x| format!("{x:?}")).collect();
    format!("\n  rows: {rows}\n  cols: {cols}\n  data: [{}]", v.join(", "))
}

/// A camera_info message as a camera_calibration_parsers YAML file.
pub fn camera_info_yaml(info: &CameraInfo) -> String {
    let model = if info.distortion_model.is_empty() { "plumb_bob" } else { info.distortion_model.as_str() };
    format!(
        "image_width: {}\nimage_height: {}\ncamera_name: color\ncamera_matrix:{}\ndistortion_model: {model}\ndistortion_coefficients:{}\nrectification_matrix:{}\nprojection_matrix:{}\n",
        info.width,
        info.height,
        matrix(3, 3, &info.K),
        matrix(1, info.D.len(), &info.D),
        matrix(3, 3, &info.R),
        matrix(3, 4, &info.P),
    )
}

/// Refuses a folder that already holds views (new ones would mix with them).
pub fn check_target(dir: &Path) -> Result<()> {
    for f in ["stamps.txt", "joints.csv", "color"] {
        if dir.join(f).exists() {
            return Err(Error::input(dir, format!("already holds a views folder ({f})"))
                .with_hint("give --save-views a new or empty folder"));
        }
    }
    Ok(())
}

fn png<P: image::PixelWithColorType>(img: &image::ImageBuffer<P, Vec<P::Subpixel>>, name: &str) -> Result<Vec<u8>>
where
    [P::Subpixel]: image::EncodableLayout,
{
    let mut out = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
        .map_err(|e| Error::runtime(format!("encoding view {name}"), e.to_string()))?;
    Ok(out)
}

fn write(path: &Path, data: &[u8]) -> Result<()> {
    crate::atomic::write(path, data).map_err(|(at, e)| Error::io(at, e))
}

/// Writes `views` with their camera_info into `dir`.
pub fn write_views(dir: &Path, info: &CameraInfo, views: &[LiveView]) -> Result<()> {
    check_target(dir)?;
    let color = dir.join("color");
    std::fs::create_dir_all(&color).map_err(|e| Error::io(&color, e))?;
    let depth = dir.join("depth");
    if views.iter().any(|v| v.depth.is_some()) {
        std::fs::create_dir_all(&depth).map_err(|e| Error::io(&depth, e))?;
    }
    write(&dir.join("camera_info.yaml"), camera_info_yaml(info).as_bytes())?;
    let mut stamps = String::new();
    let mut samples = Vec::new();
    for v in views {
        write(&color.join(format!("{}.png", v.name)), &png(&v.gray, &v.name)?)?;
        if let Some(d) = &v.depth {
            write(&depth.join(format!("{}.png", v.name)), &png(d, &v.name)?)?;
        }
        stamps.push_str(&format!("{} {:?}\n", v.name, v.stamp));
        samples.extend(v.samples.iter().copied());
    }
    samples.sort_by(|a, b| a.stamp.total_cmp(&b.stamp));
    samples.dedup_by(|a, b| a.stamp == b.stamp && a.joints == b.joints);
    let mut joints = String::from("stamp,HeadYaw,HeadPitch\n");
    for s in samples {
        joints.push_str(&format!("{:?},{:?},{:?}\n", s.stamp, s.joints.yaw, s.joints.pitch));
    }
    write(&dir.join("stamps.txt"), stamps.as_bytes())?;
    write(&dir.join("joints.csv"), joints.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibrate::views::{JointSample, ViewsFolder, settle};
    use crate::perception::camera::Intrinsics;
    use crate::perception::head::HeadJoints;

    #[test]
    fn a_saved_folder_reads_back_as_the_same_views() {
        let dir = tempfile::tempdir().unwrap();
        let info = CameraInfo {
            width: 64,
            height: 48,
            distortion_model: "plumb_bob".into(),
            D: vec![0.0; 5],
            K: [60.1, 0.0, 32.25, 0.0, 60.3, 24.125, 0.0, 0.0, 1.0],
            R: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            P: [60.1, 0.0, 32.25, 0.0, 0.0, 60.3, 24.125, 0.0, 0.0, 0.0, 1.0, 0.0],
            ..Default::default()
        };
        let samples: Vec<JointSample> = (0..30)
            .map(|k| JointSample {
                stamp: 1.7e9 + 0.123456789 + k as f64 * 0.02,
                joints: HeadJoints { yaw: 0.1 + 1e-7 * k as f64, pitch: -0.2 },
            })
            .collect();
        let stamp = samples[15].stamp + 0.001;
        let gray = image::GrayImage::from_fn(64, 48, |x, y| image::Luma([(x * 3 + y) as u8]));
        let joints = settle(&samples, stamp, Default::default()).unwrap();
        let depth = image::ImageBuffer::from_fn(64, 48, |x, y| image::Luma([1000 + (x * 7 + y) as u16]));
        let v = LiveView {
            name: "000000".into(),
            stamp,
            gray: gray.clone(),
            joints,
            depth: Some(depth.clone()),
            samples: samples.clone(),
        };
        let out = dir.path().join("views");
        write_views(&out, &info, &[v]).unwrap();
        let f = ViewsFolder::open(&out).unwrap();
        assert_eq!(f.views.len(), 1);
        assert_eq!(f.views[0].stamp, stamp);
        assert_eq!(settle(&f.joints, stamp, Default::default()).unwrap(), joints);
        assert_eq!(image::open(&f.views[0].color).unwrap().to_luma8(), gray);
        let d = image::open(f.views[0].depth.as_ref().unwrap()).unwrap();
        assert_eq!(d.as_luma16().unwrap(), &depth);
        let i = Intrinsics::load(&f.camera_info).unwrap();
        assert_eq!((i.width, i.fx, i.ppy), (64, 60.1, 24.125));
        // A second session does not write into the first one's folder.
        let e = write_views(&out, &info, &[]).unwrap_err().to_string();
        assert!(e.contains("already holds a views folder"), "{e}");
    }
}
