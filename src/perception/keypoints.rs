//! The COCO-17 keypoint set that YOLO pose models predict, and the 2D person record.
//!
//! A keypoint is missing when its score is 0: the decoder marks so a keypoint whose centre
//! falls outside the image (it is never clamped to the border). Every consumer already treats
//! a low score as absent. In JSON (`detect --json`, recorded detections) a missing keypoint is
//! `null`, and `null` reads back as missing; `[x, y, score]` triples read as before.

use serde::de::Error as _;
use serde::ser::SerializeSeq;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Number of keypoints per person (COCO).
pub const NUM_KEYPOINTS: usize = 17;

/// Keypoint names in COCO order (the order of the model's output and of every JSON record).
pub const KEYPOINT_NAMES: [&str; NUM_KEYPOINTS] = [
    "nose",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
];

/// Indices of the keypoints, by name. "Left" is the person's own left.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(usize)]
pub enum Kp {
    Nose = 0,
    LeftEye,
    RightEye,
    LeftEar,
    RightEar,
    LeftShoulder,
    RightShoulder,
    LeftElbow,
    RightElbow,
    LeftWrist,
    RightWrist,
    LeftHip,
    RightHip,
    LeftKnee,
    RightKnee,
    LeftAnkle,
    RightAnkle,
}

/// Limbs drawn between keypoints (the COCO skeleton).
pub const SKELETON: [(Kp, Kp); 16] = [
    (Kp::LeftAnkle, Kp::LeftKnee),
    (Kp::LeftKnee, Kp::LeftHip),
    (Kp::RightAnkle, Kp::RightKnee),
    (Kp::RightKnee, Kp::RightHip),
    (Kp::LeftHip, Kp::RightHip),
    (Kp::LeftShoulder, Kp::LeftHip),
    (Kp::RightShoulder, Kp::RightHip),
    (Kp::LeftShoulder, Kp::RightShoulder),
    (Kp::LeftShoulder, Kp::LeftElbow),
    (Kp::RightShoulder, Kp::RightElbow),
    (Kp::LeftElbow, Kp::LeftWrist),
    (Kp::RightElbow, Kp::RightWrist),
    (Kp::Nose, Kp::LeftEye),
    (Kp::Nose, Kp::RightEye),
    (Kp::LeftEye, Kp::LeftEar),
    (Kp::RightEye, Kp::RightEar),
];

/// One detected person in image pixels: box `[x1, y1, x2, y2]`, person score, and 17
/// keypoints `[x, y, score]` in COCO order.
///
/// Pixel coordinates follow the model's convention: the top-left pixel spans `0..1`, so its
/// centre is at 0.5.
/// Missing keypoints (score 0, or `null` in JSON) are [`MISSING`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Person2D {
    pub bbox: [f32; 4],
    pub score: f32,
    #[serde(serialize_with = "serialize_keypoints", deserialize_with = "deserialize_keypoints")]
    pub keypoints: [[f32; 3]; NUM_KEYPOINTS],
}

/// A missing keypoint: score 0 (below every threshold), at the origin.
pub const MISSING: [f32; 3] = [0.0, 0.0, 0.0];

/// Whether a keypoint `[x, y, score]` is missing (its score is not positive).
pub fn is_missing(k: &[f32; 3]) -> bool {
    k[2].is_nan() || k[2] <= 0.0
}

/// The keypoint `[x, y, score]` in source-image pixels of a `width` x `height` image, or
/// [`MISSING`] when its centre lies outside `[0, width) x [0, height)` (or is not a number).
pub fn in_image(k: [f32; 3], width: u32, height: u32) -> [f32; 3] {
    let [x, y, _] = k;
    if (0.0..width as f32).contains(&x) && (0.0..height as f32).contains(&y) { k } else { MISSING }
}

/// Keypoints as a JSON array of `[x, y, score]` triples, `null` for a missing one.
fn serialize_keypoints<S: Serializer>(kps: &[[f32; 3]; NUM_KEYPOINTS], s: S) -> Result<S::Ok, S::Error> {
    let mut seq = s.serialize_seq(Some(NUM_KEYPOINTS))?;
    for k in kps {
        seq.serialize_element(&(!is_missing(k)).then_some(k))?;
    }
    seq.end()
}

/// 17 keypoints, each `[x, y, score]` or `null` (missing).
fn deserialize_keypoints<'de, D: Deserializer<'de>>(d: D) -> Result<[[f32; 3]; NUM_KEYPOINTS], D::Error> {
    let list: Vec<Option<[f32; 3]>> = Vec::deserialize(d)?;
    if list.len() != NUM_KEYPOINTS {
        return Err(D::Error::invalid_length(list.len(), &"17 keypoints ([x, y, score] or null)"));
    }
    let mut out = [MISSING; NUM_KEYPOINTS];
    for (o, k) in out.iter_mut().zip(list) {
        *o = k.filter(|k| !is_missing(k)).unwrap_or(MISSING);
    }
    Ok(out)
}

impl Person2D {
    /// The keypoint `k` as `[x, y, score]`.
    pub fn kp(&self, k: Kp) -> [f32; 3] {
        self.keypoints[k as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keypoints_outside_the_image_are_missing() {
        let (w, h) = (640, 480);
        assert_eq!(in_image([0.0, 0.0, 0.9], w, h), [0.0, 0.0, 0.9]);
        assert_eq!(in_image([639.9, 479.9, 0.9], w, h), [639.9, 479.9, 0.9]);
        for [x, y] in [[-0.1, 10.0], [640.0, 10.0], [10.0, 480.0], [10.0, -3.0], [f32::NAN, 1.0]] {
            let k = in_image([x, y, 0.9], w, h);
            assert_eq!(k, MISSING, "({x}, {y})");
            assert!(is_missing(&k));
        }
    }

    #[test]
    fn missing_keypoints_are_null_in_json_and_read_back_missing() {
        let mut keypoints = [[10.0, 20.0, 0.75]; NUM_KEYPOINTS];
        keypoints[3] = MISSING;
        let p = Person2D { bbox: [1.0, 2.0, 3.0, 4.0], score: 0.5, keypoints };
        let v = serde_json::to_value(&p).unwrap();
        let kps = v["keypoints"].as_array().unwrap();
        assert_eq!(kps.len(), 17);
        assert!(kps[3].is_null());
        assert_eq!(kps[2], serde_json::json!([10.0, 20.0, 0.75]));
        assert_eq!(serde_json::from_value::<Person2D>(v).unwrap(), p);
        // Today's files: all triples, including a score-0 one, which is missing.
        let mut old = vec![serde_json::json!([5.0, 6.0, 0.5]); 17];
        old[0] = serde_json::json!([5.0, 6.0, 0.0]);
        let back: Person2D =
            serde_json::from_value(serde_json::json!({"bbox": [0, 0, 1, 1], "score": 0.9, "keypoints": old})).unwrap();
        assert_eq!(back.keypoints[1], [5.0, 6.0, 0.5]);
        assert_eq!(back.keypoints[0], MISSING);
        // A wrong count or a bad element is an error, not a panic.
        for bad in [serde_json::json!(vec![serde_json::Value::Null; 16]), serde_json::json!(vec![[1.0, 2.0]; 17])] {
            let r = serde_json::from_value::<Person2D>(
                serde_json::json!({"bbox": [0, 0, 1, 1], "score": 0.9, "keypoints": bad}),
            );
            assert!(r.is_err());
        }
    }
}
