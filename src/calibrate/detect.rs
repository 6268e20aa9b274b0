//! AprilTag 3 detection through the `apriltag` crate (the bundled C library).
//!
//! Pixel convention: the C library puts the centre of pixel `(i, j)` at `(i + 0.5, j + 0.5)`;
//! ROS camera_info and OpenCV intrinsics (and [`crate::perception::camera`]) put it at
//! `(i, j)`. Corners are moved by [`APRILTAG_PIXEL_OFFSET`] here, once, so everything after
//! this module is in the ROS convention. Forgetting it biases every tag pose by half a pixel
//! (about 0.7 mm sideways at 1.3 m with fx = 910, and more in the hand-eye solution).

use image::GrayImage;

/// What the C library adds to a pixel's index to get its centre.
pub const APRILTAG_PIXEL_OFFSET: f64 = 0.5;

/// The tag families `--tag-family` accepts.
pub const FAMILIES: [&str; 4] = ["tag36h11", "tag25h9", "tag16h5", "tagStandard41h12"];

/// One detected tag, corners in the ROS pixel convention, in the C library's order (see
/// [`super::tag_corners`]).
#[derive(Clone, Debug, PartialEq)]
pub struct TagDetection {
    pub id: usize,
    pub hamming: usize,
    pub decision_margin: f32,
    pub corners: [[f64; 2]; 4],
}

/// A detector for one family.
pub struct TagDetector {
    inner: apriltag::Detector,
}

impl TagDetector {
    /// A detector of `family` (one of [`FAMILIES`]) correcting up to 1 bit (full-resolution
    /// quads, edge refinement on).
    pub fn new(family: &str) -> Result<Self, String> {
        let fam = match family {
            "tag36h11" => apriltag::Family::tag_36h11(),
            "tag25h9" => apriltag::Family::tag_25h9(),
            "tag16h5" => apriltag::Family::tag_16h5(),
            "tagStandard41h12" => apriltag::Family::tag_standard_41h12(),
            other => return Err(format!("unknown tag family '{other}' (known: {})", FAMILIES.join(", "))),
        };
        let mut inner = apriltag::Detector::builder()
            .add_family_bits(fam, 1)
            .build()
            .map_err(|e| format!("the AprilTag detector could not be created: {e}"))?;
        inner.set_decimation(1.0);
        inner.set_refine_edges(true);
        inner.set_thread_number(1);
        Ok(TagDetector { inner })
    }

    /// All tags in a grey image.
    pub fn detect(&mut self, gray: &GrayImage) -> Vec<TagDetection> {
        let (w, h) = (gray.width() as usize, gray.height() as usize);
        let Ok(mut img) = apriltag::Image::zeros_with_alignment(w, h, apriltag::image_buf::DEFAULT_ALIGNMENT_U8) else {
            return Vec::new();
        };
        for (x, y, p) in gray.enumerate_pixels() {
            img[(x as usize, y as usize)] = p.0[0];
        }
        self.inner
            .detect(&img)
            .into_iter()
            .map(|d| TagDetection {
                id: d.id(),
                hamming: d.hamming(),
                decision_margin: d.decision_margin(),
                corners: d.corners().map(|[u, v]| [u - APRILTAG_PIXEL_OFFSET, v - APRILTAG_PIXEL_OFFSET]),
            })
            .collect()
    }
}
