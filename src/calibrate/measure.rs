//! One view's image to a measured view, the same for every source (`--views`, `--bag`, `--ros`):
//! the tag's detection (the `--tag-id` one, or the first id seen), its pose and the flip checks
//! ([`super::solve::measure_view`]), and the depth points on the tag when there is a depth image.

use image::{GrayImage, ImageBuffer, Luma};

use super::depth_check;
use super::detect::{FAMILIES, TagDetector};
use super::solve::{self, Measured, Options};
use crate::perception::camera::Intrinsics;
use crate::perception::head::HeadJoints;

/// A 16-bit depth image aligned to colour, millimetres.
pub type DepthMm = ImageBuffer<Luma<u16>, Vec<u16>>;

/// Detects and measures views, remembering the tag's id between them.
pub struct Measurer {
    detector: TagDetector,
    family: String,
    tag_id: Option<usize>,
    seen_any_tag: bool,
    opts: Options,
}

impl Measurer {
    /// A measurer of `family` tags; `tag_id` is the tag to use (default: the first one seen).
    pub fn new(family: &str, tag_id: Option<usize>, opts: Options) -> Result<Self, String> {
        let detector =
            TagDetector::new(family).map_err(|e| format!("{e}; --tag-family is one of {}", FAMILIES.join(", ")))?;
        Ok(Measurer { detector, family: family.to_string(), tag_id, seen_any_tag: false, opts })
    }

    pub fn options(&self) -> &Options {
        &self.opts
    }

    /// The tag's id: the one asked for, or the first one seen.
    pub fn tag_id(&self) -> Option<usize> {
        self.tag_id
    }

    /// Whether any tag of the family was seen in any image so far.
    pub fn seen_any_tag(&self) -> bool {
        self.seen_any_tag
    }

    pub fn family(&self) -> &str {
        &self.family
    }

    /// The view of `gray` at these head angles, or why it is not used (no tag, a face-on or
    /// ambiguous tag). The image must have the intrinsics' size ([`size_mismatch`]).
    pub fn measure(
        &mut self,
        name: &str,
        joints: HeadJoints,
        gray: &GrayImage,
        depth: Option<&DepthMm>,
        intr: &Intrinsics,
    ) -> Result<Measured, String> {
        let dets = self.detector.detect(gray);
        self.seen_any_tag |= !dets.is_empty();
        if self.tag_id.is_none() {
            self.tag_id = dets.first().map(|d| d.id);
        }
        let Some(det) = dets.iter().find(|d| Some(d.id) == self.tag_id) else {
            let id = self.tag_id.map(|i| format!(" with id {i}")).unwrap_or_default();
            return Err(format!("no {} tag{id} found", self.family));
        };
        let mut m = solve::measure_view(name, joints, det, intr, &self.opts)?;
        if let Some(depth) = depth {
            m.depth_points = Some(depth_check::points_in_quad(depth, intr, &m.corners_px, 0.8, 0.001));
        }
        Ok(m)
    }
}

/// Why an image cannot be measured with these intrinsics: its size is not theirs.
pub fn size_mismatch(gray: &GrayImage, intr: &Intrinsics) -> Option<String> {
    (gray.dimensions() != (intr.width, intr.height))
        .then(|| format!("{}x{} but camera_info says {}x{}", gray.width(), gray.height(), intr.width, intr.height))
}
