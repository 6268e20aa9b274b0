//! The drift check: do a built engine's detections match the ONNX model's on the same images?
//! FP16 pose engines have been seen to lose people and move keypoints, so an engine becomes
//! active only when, on the reference images, people are matched one to one by box IoU
//! (greedy, best pair first, at least [`MATCH_IOU`]) and:
//!
//! - no confident person (score >= [`Tolerance::confident`]) is lost or added;
//! - the smallest IoU of a matched pair is at least `min_iou` (default 0.85);
//! - keypoints confident in the reference (score >= 0.5) move at most `max_keypoint_px`
//!   (default 8 px) and on average at most `mean_keypoint_px` (default 2 px);
//! - no matched person's score changes by more than `max_score_change` (default 0.1).
//!
//! The defaults leave room for FP16 rounding (well under a pixel on 640-wide inputs) and
//! refuse what changes what the robot sees. Pure: the detections come from elsewhere.

use serde::{Deserialize, Serialize};

use crate::perception::decode::iou;
use crate::perception::keypoints::Person2D;

/// Two boxes below this IoU are different people.
pub const MATCH_IOU: f32 = 0.5;
/// A keypoint counts in the distances when the reference scores it this high.
pub const KEYPOINT_SCORE: f32 = 0.5;

/// How much an engine may differ from the ONNX model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tolerance {
    pub min_iou: f32,
    pub max_keypoint_px: f32,
    pub mean_keypoint_px: f32,
    pub max_score_change: f32,
    /// People scored below this (in their own run) may come and go without counting.
    pub confident: f32,
}

impl Default for Tolerance {
    fn default() -> Self {
        Tolerance { min_iou: 0.85, max_keypoint_px: 8.0, mean_keypoint_px: 2.0, max_score_change: 0.1, confident: 0.5 }
    }
}

/// The comparison over every reference image.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DriftReport {
    pub images: usize,
    pub people_onnx: usize,
    pub people_engine: usize,
    pub matched: usize,
    pub lost: usize,
    pub added: usize,
    pub min_iou: Option<f32>,
    pub max_keypoint_px: Option<f32>,
    pub mean_keypoint_px: Option<f32>,
    pub max_score_change: Option<f32>,
    pub tolerance: Option<Tolerance>,
    /// What exceeded the tolerance, with the amounts; empty when the engine passes.
    pub problems: Vec<String>,
}

impl DriftReport {
    pub fn passed(&self) -> bool {
        self.problems.is_empty()
    }
}

/// Greedy one-to-one matching by IoU, best pair first: `(reference index, engine index, iou)`.
pub fn match_people(reference: &[Person2D], engine: &[Person2D]) -> Vec<(usize, usize, f32)> {
    let mut pairs: Vec<(usize, usize, f32)> = Vec::new();
    for (i, r) in reference.iter().enumerate() {
        for (j, e) in engine.iter().enumerate() {
            let v = iou(&r.bbox, &e.bbox);
            if v >= MATCH_IOU {
                pairs.push((i, j, v));
            }
        }
    }
    pairs.sort_by(|a, b| b.2.total_cmp(&a.2));
    let (mut used_r, mut used_e) = (vec![false; reference.len()], vec![false; engine.len()]);
    let mut out = Vec::new();
    for (i, j, v) in pairs {
        if !used_r[i] && !used_e[j] {
            used_r[i] = true;
            used_e[j] = true;
            out.push((i, j, v));
        }
    }
    out
}

/// Compares the engine's people with the reference's, image by image (same order).
pub fn compare(reference: &[Vec<Person2D>], engine: &[Vec<Person2D>], tol: &Tolerance) -> DriftReport {
    let mut r = DriftReport { images: reference.len(), tolerance: Some(tol.clone()), ..Default::default() };
    let (mut dist_sum, mut dist_n) = (0f64, 0usize);
    let empty = Vec::new();
    for (k, refs) in reference.iter().enumerate() {
        let engs = engine.get(k).unwrap_or(&empty);
        r.people_onnx += refs.len();
        r.people_engine += engs.len();
        let pairs = match_people(refs, engs);
        r.matched += pairs.len();
        let matched_r: Vec<usize> = pairs.iter().map(|p| p.0).collect();
        let matched_e: Vec<usize> = pairs.iter().map(|p| p.1).collect();
        r.lost += (0..refs.len()).filter(|i| !matched_r.contains(i) && refs[*i].score >= tol.confident).count();
        r.added += (0..engs.len()).filter(|j| !matched_e.contains(j) && engs[*j].score >= tol.confident).count();
        for (i, j, v) in pairs {
            let (a, b) = (&refs[i], &engs[j]);
            r.min_iou = Some(r.min_iou.map_or(v, |m| m.min(v)));
            let ds = (a.score - b.score).abs();
            r.max_score_change = Some(r.max_score_change.map_or(ds, |m| m.max(ds)));
            for (ka, kb) in a.keypoints.iter().zip(&b.keypoints) {
                if ka[2] < KEYPOINT_SCORE {
                    continue;
                }
                // A confident reference keypoint the engine drops (score 0) is as far as it gets.
                let d = if kb[2] <= 0.0 { f32::INFINITY } else { (ka[0] - kb[0]).hypot(ka[1] - kb[1]) };
                r.max_keypoint_px = Some(r.max_keypoint_px.map_or(d, |m| m.max(d)));
                dist_sum += f64::from(d);
                dist_n += 1;
            }
        }
    }
    r.mean_keypoint_px = (dist_n > 0).then(|| (dist_sum / dist_n as f64) as f32);
    let mut p = Vec::new();
    if r.lost > 0 {
        p.push(format!("{} of {} people lost", r.lost, r.people_onnx));
    }
    if r.added > 0 {
        p.push(format!("{} people added", r.added));
    }
    if let Some(v) = r.min_iou.filter(|v| *v < tol.min_iou) {
        p.push(format!("box IoU down to {v:.3} (tolerance {:.3})", tol.min_iou));
    }
    if let Some(v) = r.max_keypoint_px.filter(|v| *v > tol.max_keypoint_px) {
        p.push(format!("a keypoint moved {v:.1} px (tolerance {:.1} px)", tol.max_keypoint_px));
    }
    if let Some(v) = r.mean_keypoint_px.filter(|v| *v > tol.mean_keypoint_px) {
        p.push(format!("keypoints moved {v:.2} px on average (tolerance {:.2} px)", tol.mean_keypoint_px));
    }
    if let Some(v) = r.max_score_change.filter(|v| *v > tol.max_score_change) {
        p.push(format!("a score changed by {v:.3} (tolerance {:.3})", tol.max_score_change));
    }
    r.problems = p;
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn person(x: f32, score: f32) -> Person2D {
        let mut keypoints = [[0.0f32; 3]; 17];
        for (i, k) in keypoints.iter_mut().enumerate() {
            *k = [x + 10.0 + i as f32, 50.0 + 5.0 * i as f32, 0.9];
        }
        Person2D { bbox: [x, 40.0, x + 100.0, 240.0], score, keypoints }
    }

    #[test]
    fn identical_detections_pass_with_zero_drift() {
        let a = vec![vec![person(0.0, 0.9), person(300.0, 0.8)]];
        let r = compare(&a, &a, &Tolerance::default());
        assert!(r.passed(), "{:?}", r.problems);
        assert_eq!((r.matched, r.lost, r.added), (2, 0, 0));
        assert_eq!((r.min_iou, r.max_keypoint_px, r.mean_keypoint_px), (Some(1.0), Some(0.0), Some(0.0)));
    }

    #[test]
    fn a_moved_keypoint_is_measured_by_hand() {
        let reference = vec![vec![person(0.0, 0.9)]];
        let mut moved = person(0.0, 0.85);
        moved.keypoints[3][0] += 3.0;
        moved.keypoints[3][1] += 4.0; // 5 px
        let r = compare(&reference, &[vec![moved]], &Tolerance::default());
        assert_eq!(r.max_keypoint_px, Some(5.0));
        assert!((r.mean_keypoint_px.unwrap() - 5.0 / 17.0).abs() < 1e-6);
        assert!((r.max_score_change.unwrap() - 0.05).abs() < 1e-6);
        assert!(r.passed());
        // Mutation: 3 px more on the same keypoint (hypot(6, 8) = 10 px) crosses the 8 px tolerance.
        let mut far = person(0.0, 0.9);
        far.keypoints[3][0] += 6.0;
        far.keypoints[3][1] += 8.0;
        let r = compare(&reference, &[vec![far]], &Tolerance::default());
        assert_eq!(r.max_keypoint_px, Some(10.0));
        assert!(r.problems.iter().any(|p| p.contains("10.0 px")), "{:?}", r.problems);
    }

    #[test]
    fn a_lost_person_is_refused_and_a_faint_one_is_not() {
        let reference = vec![vec![person(0.0, 0.9), person(300.0, 0.3)]];
        let only_first = vec![vec![person(0.0, 0.9)]];
        assert!(compare(&reference, &only_first, &Tolerance::default()).passed(), "a faint person may go");
        let none = vec![vec![person(300.0, 0.3)]];
        let r = compare(&reference, &none, &Tolerance::default());
        assert_eq!(r.lost, 1);
        assert!(r.problems[0].contains("1 of 2 people lost"), "{:?}", r.problems);
    }

    #[test]
    fn matching_is_one_to_one_best_first() {
        let refs = vec![person(0.0, 0.9), person(20.0, 0.9)];
        let engs = vec![person(19.0, 0.9)];
        assert_eq!(match_people(&refs, &engs).iter().map(|p| (p.0, p.1)).collect::<Vec<_>>(), vec![(1, 0)]);
    }
}
