//! From ROS messages to the perception stages' types: `sensor_msgs/Image` to an RGB (or grey) image
//! (`rgb8`, `bgr8`, `rgba8`, `bgra8`, `mono8`) or a depth image (`16UC1`/`mono16`, integer
//! units times the depth scale, millimetres on a RealSense; `32FC1`, metres), checked against
//! its own `step`, size and endianness; `CameraInfo` to [`Intrinsics`]; and the RealSense
//! driver's `Extrinsics` to a rigid transform.
//!
//! The two depth encodings differ by a factor of 1000 when mixed up, a bug another HRI node
//! shipped: here each is read by its encoding, never guessed.

use image::{GrayImage, ImageBuffer, Luma, RgbImage};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::msgs::{realsense2_camera, sensor_msgs, std_msgs};
use crate::perception::camera::{Intrinsics, distortion_from_ros};
use crate::perception::depth::{DepthData, DepthImage};

/// A message stamp in seconds.
pub fn stamp_secs(header: &std_msgs::Header) -> f64 {
    header.stamp.secs as u32 as f64 + header.stamp.nsecs as f64 * 1e-9
}

/// The rows of an image message, each `row_bytes` long, checked against `step` and `data`.
fn rows(msg: &sensor_msgs::Image, bytes_per_pixel: usize) -> Result<impl Iterator<Item = &[u8]>, String> {
    let (w, h, step) = (msg.width as usize, msg.height as usize, msg.step as usize);
    let row_bytes = w * bytes_per_pixel;
    if w == 0 || h == 0 {
        return Err(format!("{}x{} image is empty", msg.width, msg.height));
    }
    if step < row_bytes {
        return Err(format!("step {step} is shorter than a row of {w} {} pixels ({row_bytes} bytes)", msg.encoding));
    }
    if msg.data.len() < step * (h - 1) + row_bytes {
        return Err(format!(
            "{} bytes of data for {w}x{h} {} with step {step} (needs {})",
            msg.data.len(),
            msg.encoding,
            step * h
        ));
    }
    Ok((0..h).map(move |y| &msg.data[y * step..y * step + row_bytes]))
}

/// A colour image message as RGB.
pub fn to_rgb(msg: &sensor_msgs::Image) -> Result<RgbImage, String> {
    // (bytes per pixel, byte offsets of R, G, B)
    let (bpp, [r, g, b]) = match msg.encoding.as_str() {
        "rgb8" => (3, [0, 1, 2]),
        "bgr8" => (3, [2, 1, 0]),
        "rgba8" => (4, [0, 1, 2]),
        "bgra8" => (4, [2, 1, 0]),
        "mono8" | "8UC1" => (1, [0, 0, 0]),
        other => {
            return Err(format!(
                "colour encoding '{other}' is not supported (rgb8, bgr8, rgba8, bgra8, mono8); set realsense2_camera's color format to RGB8"
            ));
        }
    };
    let mut out = Vec::with_capacity(msg.width as usize * msg.height as usize * 3);
    for row in rows(msg, bpp)? {
        for px in row.chunks_exact(bpp) {
            out.extend_from_slice(&[px[r], px[g], px[b]]);
        }
    }
    Ok(RgbImage::from_raw(msg.width, msg.height, out).expect("the buffer has width x height pixels"))
}

/// A colour image message as grey (`mono8` as it is, colour by its luma).
pub fn to_gray(msg: &sensor_msgs::Image) -> Result<GrayImage, String> {
    if matches!(msg.encoding.as_str(), "mono8" | "8UC1") {
        let mut out = Vec::with_capacity(msg.width as usize * msg.height as usize);
        for row in rows(msg, 1)? {
            out.extend_from_slice(row);
        }
        return Ok(GrayImage::from_raw(msg.width, msg.height, out).expect("the buffer has width x height pixels"));
    }
    Ok(image::DynamicImage::ImageRgb8(to_rgb(msg)?).to_luma8())
}

/// A 16-bit depth image message (`16UC1`/`mono16`) as it is, in its integer units (millimetres
/// on a RealSense), rows packed.
pub fn to_depth_u16(msg: &sensor_msgs::Image) -> Result<ImageBuffer<Luma<u16>, Vec<u16>>, String> {
    if !matches!(msg.encoding.as_str(), "16UC1" | "mono16") {
        return Err(format!("depth encoding '{}' is not 16-bit (16UC1, mono16)", msg.encoding));
    }
    let big = msg.is_bigendian != 0;
    let mut v = Vec::with_capacity(msg.width as usize * msg.height as usize);
    for row in rows(msg, 2)? {
        v.extend(
            row.chunks_exact(2)
                .map(|c| if big { u16::from_be_bytes([c[0], c[1]]) } else { u16::from_le_bytes([c[0], c[1]]) }),
        );
    }
    Ok(ImageBuffer::from_raw(msg.width, msg.height, v).expect("the buffer has width x height pixels"))
}

/// A depth image message; `scale` is metres per unit of integer depth.
pub fn to_depth(msg: &sensor_msgs::Image, scale: f32) -> Result<DepthImage, String> {
    let big = msg.is_bigendian != 0;
    let data = match msg.encoding.as_str() {
        "16UC1" | "mono16" => {
            let mut v = Vec::with_capacity(msg.width as usize * msg.height as usize);
            for row in rows(msg, 2)? {
                v.extend(row.chunks_exact(2).map(|c| {
                    let raw = [c[0], c[1]];
                    if big { u16::from_be_bytes(raw) } else { u16::from_le_bytes(raw) }
                }));
            }
            DepthData::U16 { data: v, scale }
        }
        "32FC1" => {
            let mut v = Vec::with_capacity(msg.width as usize * msg.height as usize);
            for row in rows(msg, 4)? {
                v.extend(row.chunks_exact(4).map(|c| {
                    let raw = [c[0], c[1], c[2], c[3]];
                    if big { f32::from_be_bytes(raw) } else { f32::from_le_bytes(raw) }
                }));
            }
            DepthData::F32(v)
        }
        other => {
            return Err(format!(
                "depth encoding '{other}' is not supported: 16UC1 (millimetres, times the depth scale) or 32FC1 (metres)"
            ));
        }
    };
    Ok(DepthImage { width: msg.width, height: msg.height, data })
}

/// A camera_info message as intrinsics.
pub fn to_intrinsics(msg: &sensor_msgs::CameraInfo) -> Result<Intrinsics, String> {
    let k = &msg.K;
    let distortion = distortion_from_ros(&msg.distortion_model, &msg.D)?;
    let i = Intrinsics {
        width: msg.width,
        height: msg.height,
        fx: k[0] as f32,
        fy: k[4] as f32,
        ppx: k[2] as f32,
        ppy: k[5] as f32,
        distortion,
    };
    if msg.width == 0 || msg.height == 0 || !(i.fx > 0.0 && i.fy > 0.0) {
        return Err(format!(
            "camera_info has size {}x{} and focal lengths {} {}: not calibrated",
            msg.width, msg.height, i.fx, i.fy
        ));
    }
    Ok(i)
}

/// The driver's depth-to-colour extrinsics (rotation column-major, translation in metres) as
/// the transform of points from the depth optical frame to the colour optical frame.
pub fn to_isometry(msg: &realsense2_camera::Extrinsics) -> Result<Isometry3<f32>, String> {
    let r = &msg.rotation;
    let t = &msg.translation;
    if r.iter().chain(t.iter()).any(|v| !v.is_finite()) {
        return Err("extrinsics have a value that is not finite".to_string());
    }
    let m = Matrix3::from_column_slice(&r.iter().map(|v| *v as f32).collect::<Vec<_>>());
    let det = m.determinant();
    if (det - 1.0).abs() > 1e-3 || (m.transpose() * m - Matrix3::identity()).abs().max() > 1e-3 {
        return Err(format!("the extrinsic rotation is not a rotation (determinant {det:.4})"));
    }
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
    Ok(Isometry3::from_parts(Translation3::from(Vector3::new(t[0] as f32, t[1] as f32, t[2] as f32)), rotation))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(encoding: &str, w: u32, h: u32, step: u32, data: Vec<u8>) -> sensor_msgs::Image {
        sensor_msgs::Image { height: h, width: w, encoding: encoding.into(), step, data, ..Default::default() }
    }

    #[test]
    fn colour_encodings_give_the_same_rgb() {
        // 2x1: a red and a blue pixel, rows padded to 8 bytes.
        let rgb = image("rgb8", 2, 1, 8, vec![255, 0, 0, 0, 0, 255, 9, 9]);
        let bgr = image("bgr8", 2, 1, 8, vec![0, 0, 255, 255, 0, 0, 9, 9]);
        let bgra = image("bgra8", 2, 1, 8, vec![0, 0, 255, 7, 255, 0, 0, 7]);
        let want = to_rgb(&rgb).unwrap();
        assert_eq!(want.get_pixel(0, 0).0, [255, 0, 0]);
        assert_eq!(want.get_pixel(1, 0).0, [0, 0, 255]);
        assert_eq!(to_rgb(&bgr).unwrap(), want);
        assert_eq!(to_rgb(&bgra).unwrap(), want);
        assert!(to_rgb(&image("yuv422", 2, 1, 4, vec![0; 4])).unwrap_err().contains("yuv422"));
    }

    #[test]
    fn malformed_images_are_refused() {
        assert!(to_rgb(&image("rgb8", 2, 2, 6, vec![0; 11])).unwrap_err().contains("11 bytes"));
        assert!(to_rgb(&image("rgb8", 2, 2, 4, vec![0; 12])).unwrap_err().contains("step 4"));
        assert!(to_depth(&image("16UC1", 0, 2, 0, vec![]), 0.001).unwrap_err().contains("empty"));
    }

    #[test]
    fn both_depth_encodings_give_metres() {
        // 1500 mm as 16UC1, and 1.5 m as 32FC1, little and big endian.
        let mm = image("16UC1", 1, 1, 2, 1500u16.to_le_bytes().to_vec());
        let mm_be = sensor_msgs::Image { is_bigendian: 1, ..image("16UC1", 1, 1, 2, 1500u16.to_be_bytes().to_vec()) };
        let m = image("32FC1", 1, 1, 4, 1.5f32.to_le_bytes().to_vec());
        for msg in [&mm, &mm_be, &m] {
            let d = to_depth(msg, 0.001).unwrap();
            assert!((d.metres(0, 0).unwrap() - 1.5).abs() < 1e-6, "{}", msg.encoding);
        }
        // A D400 set to 0.1 mm units.
        assert!((to_depth(&mm, 0.0001).unwrap().metres(0, 0).unwrap() - 0.15).abs() < 1e-6);
        assert!(to_depth(&image("8UC1", 1, 1, 1, vec![1]), 0.001).unwrap_err().contains("16UC1"));
    }

    #[test]
    fn extrinsics_are_column_major() {
        // A 90 degree rotation about z, column-major: the first column is R * x = y.
        let msg = realsense2_camera::Extrinsics {
            rotation: [0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            translation: [0.015, 0.0, 0.0],
            ..Default::default()
        };
        let iso = to_isometry(&msg).unwrap();
        let p = iso * nalgebra::Point3::new(1.0, 0.0, 0.0);
        assert!((p.coords - Vector3::new(0.015, 1.0, 0.0)).norm() < 1e-6, "{p}");
        let bad = realsense2_camera::Extrinsics { rotation: [2.0; 9], ..msg };
        assert!(to_isometry(&bad).is_err());
    }
}
