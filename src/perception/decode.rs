//! Decoding of the YOLO pose output `1 x 56 x N` into people, as Ultralytics does it:
//! keep candidates whose person score is above the threshold (strictly), greedy NMS
//! (a box is dropped when its IoU with a kept box exceeds the threshold), at most
//! `max_det` people, then undo the letterbox and clip boxes to the image. A keypoint whose
//! centre falls outside the image is missing (score 0, `null` in JSON), never clamped.
//!
//! The output is channel-major: channel `c` of candidate `i` is at `c * N + i`. Channels 0-3
//! are the box centre and size, 4 the person score, 5.. the keypoints as `x, y, score`.

use super::keypoints::{NUM_KEYPOINTS, Person2D, in_image};
use super::letterbox::Letterbox;

/// Channels of a pose output: box (4), person score (1), keypoints (17 x 3).
pub const POSE_CHANNELS: usize = 4 + 1 + NUM_KEYPOINTS * 3;

/// Thresholds of the decoder (Ultralytics' defaults).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DecodeParams {
    /// Keep candidates whose score is strictly above this.
    pub conf: f32,
    /// Drop a box whose IoU with a better kept box is above this.
    pub iou: f32,
    /// At most this many people.
    pub max_det: usize,
}

impl Default for DecodeParams {
    fn default() -> Self {
        DecodeParams { conf: 0.25, iou: 0.7, max_det: 300 }
    }
}

/// A candidate before NMS, in model pixels.
struct Candidate {
    index: usize,
    score: f32,
    bbox: [f32; 4],
}

/// Area of the intersection of two `[x1, y1, x2, y2]` boxes.
pub fn intersection(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    w * h
}

/// Area of a `[x1, y1, x2, y2]` box.
pub fn area(b: &[f32; 4]) -> f32 {
    (b[2] - b[0]).max(0.0) * (b[3] - b[1]).max(0.0)
}

/// Intersection over union of two `[x1, y1, x2, y2]` boxes.
pub fn iou(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let inter = intersection(a, b);
    let union = area(a) + area(b) - inter;
    if union <= 0.0 { 0.0 } else { inter / union }
}

/// Decodes one image's output (`POSE_CHANNELS x anchors`, channel-major) into people in
/// source-image pixels, best first.
pub fn decode(output: &[f32], anchors: usize, letterbox: &Letterbox, params: &DecodeParams) -> Vec<Person2D> {
    assert_eq!(output.len(), POSE_CHANNELS * anchors, "output does not hold {POSE_CHANNELS} x {anchors} values");
    let at = |c: usize, i: usize| output[c * anchors + i];
    let mut candidates: Vec<Candidate> = (0..anchors)
        .filter(|&i| at(4, i) > params.conf)
        .map(|i| {
            let (cx, cy, w, h) = (at(0, i), at(1, i), at(2, i), at(3, i));
            Candidate { index: i, score: at(4, i), bbox: [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0] }
        })
        .collect();
    candidates.sort_by(|a, b| b.score.total_cmp(&a.score));

    let mut kept: Vec<Candidate> = Vec::new();
    for c in candidates {
        if kept.len() == params.max_det {
            break;
        }
        if kept.iter().all(|k| iou(&k.bbox, &c.bbox) <= params.iou) {
            kept.push(c);
        }
    }

    let (w, h) = (letterbox.src_w as f32, letterbox.src_h as f32);
    let to_image = |x: f32, y: f32| {
        let (x, y) = letterbox.to_source(x, y);
        (x.clamp(0.0, w), y.clamp(0.0, h))
    };
    kept.iter()
        .map(|c| {
            let (x1, y1) = to_image(c.bbox[0], c.bbox[1]);
            let (x2, y2) = to_image(c.bbox[2], c.bbox[3]);
            let mut keypoints = [[0.0; 3]; NUM_KEYPOINTS];
            for (k, kp) in keypoints.iter_mut().enumerate() {
                let (x, y) = letterbox.to_source(at(5 + 3 * k, c.index), at(6 + 3 * k, c.index));
                *kp = in_image([x, y, at(7 + 3 * k, c.index)], letterbox.src_w, letterbox.src_h);
            }
            Person2D { bbox: [x1, y1, x2, y2], score: c.score, keypoints }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A channel-major output with the given candidates (cx, cy, w, h, score); keypoints at the centre.
    fn output(cands: &[[f32; 5]]) -> Vec<f32> {
        let n = cands.len();
        let mut out = vec![0.0; POSE_CHANNELS * n];
        for (i, c) in cands.iter().enumerate() {
            for (ch, v) in c.iter().enumerate() {
                out[ch * n + i] = *v;
            }
            for k in 0..NUM_KEYPOINTS {
                out[(5 + 3 * k) * n + i] = c[0];
                out[(6 + 3 * k) * n + i] = c[1];
                out[(7 + 3 * k) * n + i] = 0.9;
            }
        }
        out
    }

    #[test]
    fn iou_by_hand() {
        // Two 10x10 boxes overlapping by 5x10: 50 / 150.
        assert!((iou(&[0.0, 0.0, 10.0, 10.0], &[5.0, 0.0, 15.0, 10.0]) - 1.0 / 3.0).abs() < 1e-6);
        assert_eq!(iou(&[0.0, 0.0, 1.0, 1.0], &[2.0, 2.0, 3.0, 3.0]), 0.0);
    }

    #[test]
    fn threshold_is_strict_and_nms_keeps_the_best() {
        let lb = Letterbox::new(640, 640, 640, 640);
        let out = output(&[
            [100.0, 100.0, 50.0, 100.0, 0.80],
            [102.0, 100.0, 50.0, 100.0, 0.90], // IoU with the first ~0.92: suppresses it
            [300.0, 300.0, 50.0, 100.0, 0.25], // exactly at the threshold: dropped
            [400.0, 300.0, 50.0, 100.0, 0.26],
        ]);
        let people = decode(&out, 4, &lb, &DecodeParams::default());
        assert_eq!(people.len(), 2);
        assert_eq!(people[0].score, 0.90);
        assert_eq!(people[0].bbox, [77.0, 50.0, 127.0, 150.0]);
        assert_eq!(people[1].score, 0.26);
    }

    #[test]
    fn iou_exactly_at_threshold_is_kept() {
        // Same height, offset so that IoU = 0.5 exactly; threshold 0.5 keeps both.
        let lb = Letterbox::new(640, 640, 640, 640);
        let out = output(&[[100.0, 100.0, 30.0, 10.0, 0.9], [110.0, 100.0, 30.0, 10.0, 0.8]]);
        let params = DecodeParams { iou: 0.5, ..Default::default() };
        assert_eq!(decode(&out, 2, &lb, &params).len(), 2);
    }

    #[test]
    fn letterbox_is_undone_and_clipped() {
        // zidane-like: 1280 x 720 source, gain 0.5, 140 px top padding.
        let lb = Letterbox::new(1280, 720, 640, 640);
        let out = output(&[[320.0, 320.0, 100.0, 600.0, 0.9]]);
        let p = &decode(&out, 1, &lb, &DecodeParams::default())[0];
        // y1 = (20 - 140) / 0.5 < 0 -> 0; y2 = (620 - 140) / 0.5 = 960 -> 720.
        assert_eq!(p.bbox, [540.0, 0.0, 740.0, 720.0]);
        assert_eq!(p.keypoints[0], [640.0, 360.0, 0.9]);
    }

    #[test]
    fn keypoints_outside_the_image_are_missing_not_clamped() {
        // 1280 x 720 source, gain 0.5, 140 px top padding: model y = 140 + 0.5 * source y.
        let lb = Letterbox::new(1280, 720, 640, 640);
        let mut out = output(&[[320.0, 320.0, 100.0, 600.0, 0.9]]);
        let mut put = |k: usize, x: f32, y: f32| {
            out[5 + 3 * k] = x;
            out[6 + 3 * k] = y;
        };
        put(1, 320.0, 100.0); // source y = -80: above the image
        put(2, 320.0, 500.0); // source y = 720: just below the last row
        put(3, 640.0, 320.0); // source x = 1280: just right of the last column
        put(4, 320.0, 499.75); // source y = 719.5: the last row's centre, inside
        put(5, 0.0, 140.0); // source (0, 0): the first pixel's corner, inside
        let p = &decode(&out, 1, &lb, &DecodeParams::default())[0];
        for k in [1, 2, 3] {
            assert_eq!(p.keypoints[k], crate::perception::keypoints::MISSING, "keypoint {k}");
        }
        assert_eq!(p.keypoints[4], [640.0, 719.5, 0.9]);
        assert_eq!(p.keypoints[5], [0.0, 0.0, 0.9]);
        assert_eq!(p.keypoints[0], [640.0, 360.0, 0.9]);
    }

    #[test]
    fn max_det_caps_the_count() {
        let lb = Letterbox::new(640, 640, 640, 640);
        let cands: Vec<[f32; 5]> = (0..10).map(|i| [20.0 + 60.0 * i as f32, 50.0, 20.0, 20.0, 0.5]).collect();
        let params = DecodeParams { max_det: 3, ..Default::default() };
        assert_eq!(decode(&output(&cands), 10, &lb, &params).len(), 3);
    }
}
