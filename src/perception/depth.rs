//! Aligned depth images: 16-bit integer depth with a scale (the RealSense default, 1 unit =
//! 1 mm) or 32-bit float metres; loading them from 16-bit PNG or PFM files; and the depth of a
//! keypoint, the nearest surface inside a small circle around it: the nearest surface near a
//! joint is the person, not the wall behind.
//!
//! The paper takes the minimum depth in the circle. With a stereo camera that minimum is the
//! most negative noise sample: the D435's RMS error grows with the square of the distance
//! (Intel's formula: z^2 x subpixel / (focal x baseline) = 0.0025 z^2 at 1280x720, 2.5 cm at
//! 3 m, 12 cm at 7 m), and the minimum of some 80 samples lies 2.4 sigma in front of the
//! surface: 30 cm at 7 m. [`DepthImage::near_surface_in_circle`] takes the median of the
//! nearest cluster instead: the samples within 3 sigma of the 10th percentile.

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};

/// The samples of a depth image.
#[derive(Clone, Debug, PartialEq)]
pub enum DepthData {
    /// Integer units; `scale` metres per unit (0.001 for millimetres). 0 means no depth.
    U16 { data: Vec<u16>, scale: f32 },
    /// Metres. 0 or not finite means no depth.
    F32(Vec<f32>),
}

/// A depth image aligned to the colour image.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthImage {
    pub width: u32,
    pub height: u32,
    pub data: DepthData,
}

impl DepthImage {
    /// Depth in metres at pixel `(x, y)`, `None` where the camera saw nothing.
    #[inline]
    pub fn metres(&self, x: u32, y: u32) -> Option<f32> {
        let i = (y * self.width + x) as usize;
        let d = match &self.data {
            DepthData::U16 { data, scale } => data[i] as f32 * scale,
            DepthData::F32(data) => data[i],
        };
        (d > 0.0 && d.is_finite()).then_some(d)
    }

    /// The depth of the nearest surface among the pixels whose centres lie within `radius`
    /// pixels of `(u, v)`: the median of the samples in `[min, max]` metres that lie within
    /// three times the camera's noise (`noise_per_m2` x z^2, plus 1 cm) of their 10th percentile.
    pub fn near_surface_in_circle(
        &self,
        u: f32,
        v: f32,
        radius: f32,
        min: f32,
        max: f32,
        noise_per_m2: f32,
    ) -> Option<f32> {
        let mut samples = Vec::with_capacity(96);
        self.for_each_in_circle(u, v, radius, min, max, |d| samples.push(d));
        nearest_cluster_median(&mut samples, noise_per_m2)
    }

    /// The minimum depth in `[min, max]` metres among the pixels whose centres lie within
    /// `radius` pixels of `(u, v)` (pixel-centre coordinates: `(0, 0)` is the top-left centre):
    /// the paper's estimate, kept for the tests that show its bias.
    #[cfg(test)]
    pub fn min_in_circle(&self, u: f32, v: f32, radius: f32, min: f32, max: f32) -> Option<f32> {
        let mut best: Option<f32> = None;
        self.for_each_in_circle(u, v, radius, min, max, |d| best = Some(best.map_or(d, |b: f32| b.min(d))));
        best
    }

    /// Calls `f` with each valid depth in `[min, max]` whose pixel centre lies within `radius` of `(u, v)`.
    fn for_each_in_circle(&self, u: f32, v: f32, radius: f32, min: f32, max: f32, mut f: impl FnMut(f32)) {
        if !(u.is_finite() && v.is_finite()) {
            return;
        }
        let r2 = radius * radius;
        let x0 = (u - radius).ceil().max(0.0) as i64;
        let x1 = ((u + radius).floor() as i64).min(self.width as i64 - 1);
        let y0 = (v - radius).ceil().max(0.0) as i64;
        let y1 = ((v + radius).floor() as i64).min(self.height as i64 - 1);
        for y in y0..=y1 {
            let dy = y as f32 - v;
            for x in x0..=x1 {
                let dx = x as f32 - u;
                if dx * dx + dy * dy > r2 {
                    continue;
                }
                if let Some(d) = self.metres(x as u32, y as u32).filter(|d| (min..=max).contains(d)) {
                    f(d);
                }
            }
        }
    }

    /// Loads a depth file: a 16-bit grayscale PNG (`scale` metres per unit) or a PFM of metres.
    pub fn load(path: &Path, scale: f32) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        if bytes.starts_with(b"Pf") || bytes.starts_with(b"PF") {
            return parse_pfm(&bytes).map_err(|reason| Error::input(path, reason));
        }
        let hint = "depth must be a 16-bit single-channel PNG (e.g. the RealSense aligned_depth_to_color image, 16UC1) or a PFM of float metres";
        let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
            .map_err(|e| Error::input(path, format!("not a readable PNG depth image: {e}")).with_hint(hint))?;
        let (width, height) = (img.width(), img.height());
        match img {
            image::DynamicImage::ImageLuma16(buf) => {
                Ok(DepthImage { width, height, data: DepthData::U16 { data: buf.into_raw(), scale } })
            }
            other => Err(Error::input(path, format!("depth image is {:?}, expected 16-bit grayscale", other.color()))
                .with_hint(hint)),
        }
    }

    /// Writes the image: 16-bit PNG for integer depth, PFM for float depth.
    pub fn save(&self, path: &Path) -> Result<()> {
        match &self.data {
            DepthData::U16 { data, .. } => {
                let img = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(self.width, self.height, data.clone())
                    .expect("buffer matches size");
                img.save(path).map_err(|e| Error::runtime(format!("writing {}", path.display()), e.to_string()))
            }
            DepthData::F32(data) => {
                let mut out = format!("Pf\n{} {}\n-1.0\n", self.width, self.height).into_bytes();
                for row in data.chunks(self.width as usize).rev() {
                    for v in row {
                        out.write_all(&v.to_le_bytes()).expect("writing to a Vec");
                    }
                }
                std::fs::write(path, out).map_err(|e| Error::io(path, e))
            }
        }
    }
}

/// Parses a grayscale PFM (`Pf`), rows stored bottom to top, endianness from the scale's sign.
/// The median of the samples within three noise sigmas (plus 1 cm) of their 10th percentile.
pub fn nearest_cluster_median(samples: &mut [f32], noise_per_m2: f32) -> Option<f32> {
    if samples.is_empty() {
        return None;
    }
    samples.sort_unstable_by(f32::total_cmp);
    let low = samples[samples.len() / 10];
    let limit = low + 3.0 * noise_per_m2 * low * low + 0.01;
    let n = samples.partition_point(|&d| d <= limit);
    Some(samples[(n - 1) / 2])
}

fn parse_pfm(bytes: &[u8]) -> std::result::Result<DepthImage, String> {
    let mut fields = Vec::new();
    let mut pos = 0;
    while fields.len() < 4 {
        while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err("truncated PFM header".to_string());
        }
        fields.push(String::from_utf8_lossy(&bytes[start..pos]).to_string());
    }
    pos += 1; // the single whitespace byte after the scale
    if fields[0] != "Pf" {
        return Err(format!("PFM type '{}' is colour; depth must be single-channel ('Pf')", fields[0]));
    }
    let parse = |s: &str| s.parse::<u32>().map_err(|_| format!("bad PFM size '{s}'"));
    let (width, height) = (parse(&fields[1])?, parse(&fields[2])?);
    let scale: f32 = fields[3].parse().map_err(|_| format!("bad PFM scale '{}'", fields[3]))?;
    let n = width as usize * height as usize;
    let body = bytes.get(pos..).unwrap_or_default();
    if width == 0 || height == 0 || body.len() != n * 4 {
        return Err(format!("PFM of {width}x{height} needs {} data bytes, the file has {}", n * 4, body.len()));
    }
    let mut data = vec![0f32; n];
    for (i, chunk) in body.chunks_exact(4).enumerate() {
        let raw = [chunk[0], chunk[1], chunk[2], chunk[3]];
        let v = if scale < 0.0 { f32::from_le_bytes(raw) } else { f32::from_be_bytes(raw) };
        let (row, col) = (i / width as usize, i % width as usize);
        data[(height as usize - 1 - row) * width as usize + col] = v;
    }
    Ok(DepthImage { width, height, data: DepthData::F32(data) })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32, mut f: impl FnMut(u32, u32) -> u16) -> DepthImage {
        let data = (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).map(|(x, y)| f(x, y)).collect();
        DepthImage { width: w, height: h, data: DepthData::U16 { data, scale: 0.001 } }
    }

    #[test]
    fn minimum_inside_the_circle_only() {
        // Background 3 m; a 1 m pixel 5 px right of the centre (inside r = 5) and a 0.5 m pixel
        // at (4, 4) from the centre (distance 5.66, outside).
        let img = image(40, 40, |x, y| match (x, y) {
            (25, 20) => 1000,
            (24, 24) => 500,
            _ => 3000,
        });
        let near = |got: Option<f32>, want: f32| got.is_some_and(|g| (g - want).abs() < 1e-6);
        assert!(near(img.min_in_circle(20.0, 20.0, 5.0, 0.1, 10.0), 1.0));
        assert!(near(img.min_in_circle(20.0, 20.0, 4.0, 0.1, 10.0), 3.0));
    }

    #[test]
    fn the_nearest_surface_is_not_biased_by_noise_at_seven_metres() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        // A person's surface at 7 m with the D435's noise (sigma 0.0025 z^2 = 12 cm) and the
        // wall at 9 m behind the right third of the circle; the truth is 7 m by construction.
        let noise = Normal::new(0.0f32, 0.0025 * 49.0).unwrap();
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let (mut median_err, mut min_err) = (0.0, 0.0);
        for _ in 0..100 {
            let img = image(40, 40, |x, _| {
                let z = if x > 23 { 9.0 } else { 7.0 + noise.sample(&mut rng) };
                (z * 1000.0).round() as u16
            });
            median_err += img.near_surface_in_circle(21.0, 20.0, 5.0, 0.2, 10.0, 0.0025).unwrap() - 7.0;
            min_err += img.min_in_circle(21.0, 20.0, 5.0, 0.2, 10.0).unwrap() - 7.0;
        }
        let (median_err, min_err) = (median_err / 100.0, min_err / 100.0);
        assert!(median_err.abs() < 0.03, "nearest-cluster median off by {median_err} m");
        assert!(min_err < -0.2, "the minimum is biased towards the camera: {min_err} m");
        // Nothing valid: no depth.
        let empty = image(10, 10, |_, _| 0);
        assert_eq!(empty.near_surface_in_circle(5.0, 5.0, 3.0, 0.2, 10.0, 0.0025), None);
    }

    #[test]
    fn holes_and_out_of_range_are_not_depth() {
        let img = image(20, 20, |x, _| if x < 10 { 0 } else { 8000 });
        assert_eq!(img.min_in_circle(3.0, 3.0, 5.0, 0.1, 10.0), None); // all holes
        assert_eq!(img.min_in_circle(15.0, 3.0, 3.0, 0.1, 6.0), None); // beyond max range
        assert!(img.min_in_circle(15.0, 3.0, 3.0, 0.1, 10.0).is_some_and(|d| (d - 8.0).abs() < 1e-5));
        // Off the image entirely.
        assert_eq!(img.min_in_circle(-50.0, 3.0, 5.0, 0.1, 10.0), None);
        assert_eq!(img.min_in_circle(f32::NAN, 3.0, 5.0, 0.1, 10.0), None);
    }

    #[test]
    fn png_and_pfm_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let png = image(7, 5, |x, y| (x * 100 + y) as u16);
        png.save(&dir.path().join("d.png")).unwrap();
        assert_eq!(DepthImage::load(&dir.path().join("d.png"), 0.001).unwrap(), png);
        let pfm = DepthImage { width: 3, height: 2, data: DepthData::F32(vec![1.0, 2.0, 3.0, 4.0, 0.0, 6.5]) };
        pfm.save(&dir.path().join("d.pfm")).unwrap();
        let back = DepthImage::load(&dir.path().join("d.pfm"), 0.001).unwrap();
        assert_eq!(back, pfm);
        assert_eq!(back.metres(1, 1), None);
        assert_eq!(back.metres(2, 1), Some(6.5));
    }

    #[test]
    fn wrong_depth_files_are_refused_clearly() {
        let dir = tempfile::tempdir().unwrap();
        let rgb = dir.path().join("rgb.png");
        image::RgbImage::new(4, 4).save(&rgb).unwrap();
        let e = DepthImage::load(&rgb, 0.001).unwrap_err().to_string();
        assert!(e.contains("rgb.png") && e.contains("16-bit"), "{e}");
        let junk = dir.path().join("junk.png");
        std::fs::write(&junk, b"not a png").unwrap();
        assert!(DepthImage::load(&junk, 0.001).unwrap_err().to_string().contains("junk.png"));
        let short = dir.path().join("short.pfm");
        std::fs::write(&short, b"Pf\n4 4\n-1.0\n\0\0\0\0").unwrap();
        assert!(DepthImage::load(&short, 0.001).unwrap_err().to_string().contains("needs 64 data bytes"));
        let e = DepthImage::load(&dir.path().join("missing.png"), 0.001).unwrap_err();
        assert_eq!(e.exit_code(), 2);
    }
}
