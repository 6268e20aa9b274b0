//! The head's joint angles over time: a time-indexed buffer of `HeadYaw`/`HeadPitch` samples,
//! interpolated at an image's stamp, shared by the live node (`/joint_states`), the bag replay
//! (recorded `/joint_states`) and frame folders (`joints.csv`).
//!
//! An image stamp between two samples gets the linear interpolation of both angles; one after
//! the newest sample (the live node, whose joints arrive with some delay) is extrapolated from
//! the last two samples; one before the oldest takes the oldest. Whatever the case, the nearest
//! sample must lie within `tolerance_s` of the stamp (0.2 s by default, three periods of
//! naoqi_driver's ~15 Hz): otherwise the angles are stale, and [`JointBuffer::at`] says so
//! instead of placing people with an old head pose.
//!
//! The joints file of a frame folder (and of `calibrate --views`) is CSV with a header line
//! naming the columns `stamp`, `HeadYaw` and `HeadPitch` (in any order; other columns are
//! ignored), then one row per sample at any rate: seconds on the frames' clock (`stamps.txt`)
//! and radians. `#` lines and blank lines are skipped. Stamps must increase and the angles
//! must be inside the URDF's ranges; an error names the file and the line.

use std::collections::VecDeque;
use std::path::Path;

use super::head::{HEAD_PITCH_JOINT, HEAD_YAW_JOINT, HeadJoints};
use crate::error::{Error, Result};

/// The name of the joints file in a frame folder.
pub const JOINTS_FILE: &str = "joints.csv";

/// A stamp farther than this from the nearest sample has stale joints, seconds.
pub const DEFAULT_TOLERANCE_S: f64 = 0.2;

/// Encoder noise allowed beyond the URDF's limits, radians (about 0.6 degrees).
pub const LIMIT_SLACK_RAD: f64 = 0.01;

/// One sample: a stamp (seconds) and the angles then.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointSample {
    pub stamp: f64,
    pub joints: HeadJoints,
}

/// How the angles at a stamp were found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Lookup {
    /// Between two samples.
    Interpolated,
    /// After the newest sample, by this many seconds (linear from the last two samples).
    Extrapolated(f64),
    /// Before the oldest sample, by this many seconds (its angles held).
    BeforeFirst(f64),
}

/// Why there are no angles for a stamp.
#[derive(Clone, Debug, PartialEq)]
pub enum Stale {
    /// No sample at all yet.
    Empty,
    /// The nearest sample is `gap_s` away from the stamp (beyond the tolerance); `newest` is
    /// the newest sample's stamp.
    TooFar { gap_s: f64, newest: f64 },
}

impl std::fmt::Display for Stale {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Stale::Empty => write!(f, "no head joint angles yet"),
            Stale::TooFar { gap_s, newest } => {
                write!(f, "the nearest head joint sample is {gap_s:.3} s away (newest at {newest:.3})")
            }
        }
    }
}

/// Why a sample was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum Refused {
    /// Its stamp is not after the newest sample's.
    NotIncreasing {
        stamp: f64,
        newest: f64,
    },
    /// A stamp or an angle is not finite, or an angle is outside the URDF's range.
    OutOfRange(HeadJoints),
    NotFinite,
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refused::NotIncreasing { stamp, newest } => {
                write!(f, "stamp {stamp} is not after the previous sample's {newest}: stamps must increase")
            }
            Refused::OutOfRange(j) => {
                let (lo, hi) = super::head::HEAD_PITCH_LIMITS_RAD;
                write!(
                    f,
                    "HeadYaw {:.4} / HeadPitch {:.4} rad is outside the URDF's ranges (HeadYaw +-{:.5}, HeadPitch {lo:.6}..{hi:.6}; radians, not degrees?)",
                    j.yaw,
                    j.pitch,
                    super::head::HEAD_YAW_LIMIT_RAD
                )
            }
            Refused::NotFinite => write!(f, "a stamp or an angle is not a finite number"),
        }
    }
}

/// Head joint samples in stamp order, the oldest dropped beyond `horizon_s` (live) or kept
/// all (files: an infinite horizon).
#[derive(Clone, Debug, PartialEq)]
pub struct JointBuffer {
    samples: VecDeque<JointSample>,
    pub tolerance_s: f64,
    pub horizon_s: f64,
}

impl Default for JointBuffer {
    fn default() -> Self {
        JointBuffer::new(DEFAULT_TOLERANCE_S, f64::INFINITY)
    }
}

impl JointBuffer {
    pub fn new(tolerance_s: f64, horizon_s: f64) -> Self {
        JointBuffer { samples: VecDeque::new(), tolerance_s, horizon_s }
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The newest sample.
    pub fn newest(&self) -> Option<&JointSample> {
        self.samples.back()
    }

    /// Adds a sample after the newest one.
    pub fn push(&mut self, stamp: f64, joints: HeadJoints) -> std::result::Result<(), Refused> {
        if !stamp.is_finite() || !joints.yaw.is_finite() || !joints.pitch.is_finite() {
            return Err(Refused::NotFinite);
        }
        if !joints.within_limits(LIMIT_SLACK_RAD) {
            return Err(Refused::OutOfRange(joints));
        }
        if let Some(last) = self.samples.back()
            && stamp <= last.stamp
        {
            return Err(Refused::NotIncreasing { stamp, newest: last.stamp });
        }
        self.samples.push_back(JointSample { stamp, joints });
        while self.samples.front().is_some_and(|s| stamp - s.stamp > self.horizon_s) && self.samples.len() > 2 {
            self.samples.pop_front();
        }
        Ok(())
    }

    /// The angles at `stamp`, or why there are none.
    pub fn at(&self, stamp: f64) -> std::result::Result<(HeadJoints, Lookup), Stale> {
        let (Some(first), Some(last)) = (self.samples.front(), self.samples.back()) else {
            return Err(Stale::Empty);
        };
        let too_far = |gap_s: f64| Stale::TooFar { gap_s, newest: last.stamp };
        if stamp >= last.stamp {
            let gap = stamp - last.stamp;
            if gap > self.tolerance_s {
                return Err(too_far(gap));
            }
            let n = self.samples.len();
            if n < 2 || gap == 0.0 {
                return Ok((last.joints, if gap == 0.0 { Lookup::Interpolated } else { Lookup::Extrapolated(gap) }));
            }
            let prev = &self.samples[n - 2];
            // Extrapolate only from a recent pair (a gap in the samples says nothing of speed).
            let j = if last.stamp - prev.stamp <= self.tolerance_s { lerp(prev, last, stamp) } else { last.joints };
            return Ok((j, Lookup::Extrapolated(gap)));
        }
        if stamp <= first.stamp {
            let gap = first.stamp - stamp;
            return if gap > self.tolerance_s {
                Err(too_far(gap))
            } else {
                Ok((first.joints, Lookup::BeforeFirst(gap)))
            };
        }
        // The first sample after the stamp; the one before it is then at or before the stamp.
        let i = self.samples.partition_point(|s| s.stamp <= stamp);
        let (a, b) = (&self.samples[i - 1], &self.samples[i]);
        let gap = (stamp - a.stamp).min(b.stamp - stamp);
        if gap > self.tolerance_s {
            return Err(too_far(gap));
        }
        Ok((lerp(a, b, stamp), Lookup::Interpolated))
    }
}

/// The head's angles a frame was placed with, as `perceive --json` prints them (`"head"`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct HeadState {
    pub yaw_deg: f64,
    pub pitch_deg: f64,
    /// Where the angles came from: the joints file or topic, or `still (why)`.
    pub source: String,
    /// Seconds past the newest sample, when extrapolated.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub extrapolated_s: Option<f64>,
}

/// Where a run takes the head's angles from.
#[derive(Clone, Debug, PartialEq)]
pub enum HeadSource {
    /// Samples of a joints file or topic, named `name`.
    Joints { name: String, buffer: JointBuffer },
    /// No joint angles: the head is taken as still at these angles, for this reason.
    Still { joints: HeadJoints, reason: String },
}

impl HeadSource {
    /// The angles at `stamp`, and how they were found.
    pub fn at(&self, stamp: f64) -> std::result::Result<(HeadJoints, HeadState), Stale> {
        let (joints, source, extrapolated_s) = match self {
            HeadSource::Still { joints, reason } => (*joints, format!("still ({reason})"), None),
            HeadSource::Joints { name, buffer } => {
                let (j, how) = buffer.at(stamp)?;
                (
                    j,
                    name.clone(),
                    match how {
                        Lookup::Extrapolated(s) => Some(s),
                        _ => None,
                    },
                )
            }
        };
        let state = HeadState {
            yaw_deg: joints.yaw.to_degrees(),
            pitch_deg: joints.pitch.to_degrees(),
            source,
            extrapolated_s,
        };
        Ok((joints, state))
    }
}

fn lerp(a: &JointSample, b: &JointSample, stamp: f64) -> HeadJoints {
    let s = (stamp - a.stamp) / (b.stamp - a.stamp);
    HeadJoints {
        yaw: a.joints.yaw + s * (b.joints.yaw - a.joints.yaw),
        pitch: a.joints.pitch + s * (b.joints.pitch - a.joints.pitch),
    }
}

/// The head's angles in a `sensor_msgs/JointState` (`name[]`, `position[]`), which may carry
/// any other joints too; why not when it lacks one of them (or its position).
pub fn head_from_joint_state(names: &[String], positions: &[f64]) -> std::result::Result<HeadJoints, String> {
    let find = |joint: &str| -> std::result::Result<f64, String> {
        let i = names
            .iter()
            .position(|n| n == joint)
            .ok_or_else(|| format!("a JointState without {joint} (it names {} joints)", names.len()))?;
        positions
            .get(i)
            .copied()
            .ok_or_else(|| format!("a JointState names {joint} at {i} but has {} positions", positions.len()))
    };
    Ok(HeadJoints { yaw: find(HEAD_YAW_JOINT)?, pitch: find(HEAD_PITCH_JOINT)? })
}

/// Reads a joints CSV file (see the module's documentation) into a buffer of this tolerance.
pub fn read_joints_csv(path: &Path, tolerance_s: f64) -> Result<JointBuffer> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse_joints_csv(&text, path, tolerance_s)
}

/// [`read_joints_csv`] of text already read; `path` names it in errors.
pub fn parse_joints_csv(text: &str, path: &Path, tolerance_s: f64) -> Result<JointBuffer> {
    let hint = "a joints file is CSV: a header line `stamp,HeadYaw,HeadPitch`, then one row per sample: seconds (the frames' clock, as stamps.txt) and radians";
    let mut lines =
        text.lines().enumerate().map(|(n, l)| (n + 1, l.trim())).filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let Some((header_line, header)) = lines.next() else {
        return Err(Error::input(path, "empty joints file: no header line").with_hint(hint));
    };
    let columns: Vec<&str> = header.split(',').map(str::trim).collect();
    let column = |name: &str| {
        columns.iter().position(|c| *c == name).ok_or_else(|| {
            Error::input(path, format!("line {header_line}: the header `{header}` has no column {name}"))
                .with_hint(hint)
        })
    };
    let (ct, cy, cp) = (column("stamp")?, column(HEAD_YAW_JOINT)?, column(HEAD_PITCH_JOINT)?);
    let mut buffer = JointBuffer::new(tolerance_s, f64::INFINITY);
    for (n, line) in lines {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != columns.len() {
            return Err(Error::input(
                path,
                format!("line {n}: {} fields, but the header has {} columns", cells.len(), columns.len()),
            )
            .with_hint(hint));
        }
        let number = |c: usize| {
            cells[c].parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                Error::input(path, format!("line {n}: {} = '{}' is not a number", columns[c], cells[c])).with_hint(hint)
            })
        };
        let (stamp, joints) = (number(ct)?, HeadJoints { yaw: number(cy)?, pitch: number(cp)? });
        buffer.push(stamp, joints).map_err(|e| {
            let fix = match e {
                Refused::NotIncreasing { .. } => "sort the rows by stamp and drop repeated rows",
                _ => "the angles are radians, as naoqi_driver's /joint_states gives them",
            };
            Error::input(path, format!("line {n}: {e}")).with_hint(fix)
        })?;
    }
    if buffer.is_empty() {
        return Err(Error::input(path, "no samples after the header").with_hint(hint));
    }
    Ok(buffer)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn j(yaw: f64, pitch: f64) -> HeadJoints {
        HeadJoints { yaw, pitch }
    }

    #[test]
    fn angles_are_interpolated_between_samples_and_extrapolated_after() {
        let mut b = JointBuffer::new(0.2, f64::INFINITY);
        b.push(10.0, j(0.0, 0.1)).unwrap();
        b.push(10.1, j(0.2, 0.3)).unwrap();
        let (at, how) = b.at(10.025).unwrap();
        assert!((at.yaw - 0.05).abs() < 1e-12 && (at.pitch - 0.15).abs() < 1e-12, "{at:?}");
        assert_eq!(how, Lookup::Interpolated);
        // After the newest: the last two samples' speed (2 rad/s), 0.05 s on.
        let (at, how) = b.at(10.15).unwrap();
        assert!((at.yaw - 0.3).abs() < 1e-9, "{at:?}");
        assert!(matches!(how, Lookup::Extrapolated(g) if (g - 0.05).abs() < 1e-9));
        // Before the first: held.
        assert_eq!(b.at(9.9).unwrap().0, j(0.0, 0.1));
        // Exactly on a sample.
        assert_eq!(b.at(10.1).unwrap().0, j(0.2, 0.3));
    }

    #[test]
    fn a_still_head_says_so() {
        let still = HeadSource::Still { joints: HeadJoints::default(), reason: "no joints file".into() };
        let (at, state) = still.at(123.0).unwrap();
        assert_eq!(at, HeadJoints::default());
        assert_eq!(state.source, "still (no joints file)");
        let mut buffer = JointBuffer::default();
        buffer.push(0.0, j(0.5, 0.0)).unwrap();
        let joints = HeadSource::Joints { name: "joints.csv".into(), buffer };
        let (_, state) = joints.at(0.1).unwrap();
        assert_eq!((state.source.as_str(), state.extrapolated_s), ("joints.csv", Some(0.1)));
        assert!((state.yaw_deg - 28.6479).abs() < 1e-3);
        assert!(joints.at(0.3).is_err());
    }

    #[test]
    fn stale_joints_are_refused_not_held() {
        let mut b = JointBuffer::new(0.2, f64::INFINITY);
        assert_eq!(b.at(1.0), Err(Stale::Empty));
        b.push(10.0, j(0.0, 0.0)).unwrap();
        b.push(11.0, j(1.0, 0.0)).unwrap();
        // 0.3 s after the newest sample.
        let e = b.at(11.3).unwrap_err();
        assert!(matches!(e, Stale::TooFar { gap_s, newest } if (gap_s - 0.3).abs() < 1e-9 && newest == 11.0));
        assert!(e.to_string().contains("0.300 s away"), "{e}");
        // In a 1 s hole between samples: 0.5 s from both.
        assert!(b.at(10.5).is_err());
        // Near one end of the hole: fine (interpolated).
        assert!((b.at(10.1).unwrap().0.yaw - 0.1).abs() < 1e-12);
        assert!(b.at(9.7).is_err());
        // After a hole, no extrapolation from the old pair: the newest is held.
        assert_eq!(b.at(11.1).unwrap().0, j(1.0, 0.0));
    }

    #[test]
    fn samples_must_increase_and_stay_in_the_urdf_ranges() {
        let mut b = JointBuffer::new(0.2, 1.0);
        b.push(1.0, j(0.0, 0.0)).unwrap();
        assert!(matches!(b.push(1.0, j(0.0, 0.0)), Err(Refused::NotIncreasing { .. })));
        assert!(matches!(b.push(0.5, j(0.0, 0.0)), Err(Refused::NotIncreasing { .. })));
        // 30 given as degrees.
        let e = b.push(2.0, j(30.0, 0.0)).unwrap_err();
        assert!(e.to_string().contains("not degrees"), "{e}");
        assert!(b.push(2.0, j(0.0, 0.7)).is_err());
        assert_eq!(b.push(2.0, j(f64::NAN, 0.0)), Err(Refused::NotFinite));
        // The horizon drops old samples (keeping two).
        for i in 2..30 {
            b.push(i as f64 * 0.1 + 1.0, j(0.0, 0.0)).unwrap();
        }
        assert!(b.len() <= 12, "{}", b.len());
    }

    #[test]
    fn a_joint_state_needs_both_head_joints() {
        let names: Vec<String> = ["HeadYaw", "HeadPitch", "HipRoll"].iter().map(|s| s.to_string()).collect();
        assert_eq!(head_from_joint_state(&names, &[0.1, -0.2, 0.0]), Ok(j(0.1, -0.2)));
        let wheels: Vec<String> = ["WheelFL", "WheelFR"].iter().map(|s| s.to_string()).collect();
        let e = head_from_joint_state(&wheels, &[0.0, 0.0]).unwrap_err();
        assert!(e.contains("without HeadYaw") && e.contains("2 joints"), "{e}");
        let e = head_from_joint_state(&names, &[0.1]).unwrap_err();
        assert!(e.contains("HeadPitch") && e.contains("1 positions"), "{e}");
    }

    #[test]
    fn joints_csv_is_read_strictly_naming_the_line() {
        let p = Path::new("rec/joints.csv");
        let b =
            parse_joints_csv("# from naoqi\nstamp, HeadPitch ,HeadYaw\n0.0,0.1,-0.5\n\n0.5,0.1,0.5\n", p, 0.3).unwrap();
        assert_eq!(b.len(), 2);
        assert!((b.at(0.25).unwrap().0.yaw).abs() < 1e-12);
        assert!((b.at(0.25).unwrap().0.pitch - 0.1).abs() < 1e-12);
        let err = |text: &str| parse_joints_csv(text, p, 0.2).unwrap_err().to_string();
        assert!(err("").contains("no header"));
        let e = err("time,HeadYaw,HeadPitch\n0,0,0\n");
        assert!(e.contains("rec/joints.csv") && e.contains("line 1") && e.contains("no column stamp"), "{e}");
        let e = err("stamp,HeadYaw,HeadPitch\n0,0,0\n0.1,zero,0\n");
        assert!(e.contains("line 3") && e.contains("HeadYaw = 'zero'"), "{e}");
        let e = err("stamp,HeadYaw,HeadPitch\n0,0,0\n0.1,0\n");
        assert!(e.contains("line 3") && e.contains("2 fields"), "{e}");
        let e = err("stamp,HeadYaw,HeadPitch\n0,0,0\n1,0,0\n0.5,0,0\n");
        assert!(e.contains("line 4") && e.contains("must increase"), "{e}");
        let e = err("stamp,HeadYaw,HeadPitch\n0,0,0\n1,-35,0\n");
        assert!(e.contains("line 3") && e.contains("outside the URDF"), "{e}");
        assert!(err("stamp,HeadYaw,HeadPitch\n").contains("no samples"));
    }
}
