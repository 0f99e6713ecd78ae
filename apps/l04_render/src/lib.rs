//! # l04_render — what the robot did, as pictures
//!
//! Reads a recorded run's `/joint_states` and base pose out of a rosbag2 bag and turns them
//! into a timeline of whole-robot poses ([`Recording::frames`]). The `l04-render` binary
//! (feature `render`) puts each pose into the MJCF model (`l04_sim`) and draws it with
//! MuJoCo's offscreen renderer. Everything here is plain data, testable without GL.
//!
//! Time is the robot's: the messages' header stamps (sim time under fake_hw), so a lockstep
//! run slower than real time still renders at its true pace.
//!
//! The base pose is the simulator's truth (`sim/odom`) when the bag has it. A real robot's
//! bag has none: the base then stays over the origin at its stand height, tilted as the IMU
//! (`imu/data`) says, and the joints move as recorded.

use std::path::Path;

use l04_bag::{BagError, BagReader};
use l04_msgs::nav_msgs::Odometry;
use l04_msgs::sensor_msgs::{Imu, JointState};
use l04_params::Robot;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum RenderInputError {
    #[error(transparent)]
    Bag(#[from] BagError),
    #[error("{bag}: no `{topic}` messages: nothing to render (record the run with the recorder's defaults)")]
    NoJointStates { bag: String, topic: String },
    #[error("--fps must be finite and in (0, 1000], got {0}")]
    Fps(f64),
}

/// A base pose in the world (position m, orientation `[w, x, y, z]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BasePose {
    pub position_m: [f64; 3],
    pub quat_wxyz: [f64; 4],
}

/// Where the frames' base pose came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BaseSource {
    /// `sim/odom`: the simulator's truth.
    SimOdom,
    /// `imu/data` orientation, the base held over the origin (a real robot's bag).
    ImuOrientation,
    /// Neither topic: upright over the origin.
    Upright,
}

impl BaseSource {
    pub fn describe(self) -> &'static str {
        match self {
            BaseSource::SimOdom => "base pose from sim/odom (simulator truth)",
            BaseSource::ImuOrientation => "no sim/odom: base held over the origin, tilted as imu/data says",
            BaseSource::Upright => "no sim/odom or imu/data: base upright over the origin",
        }
    }
}

/// One frame to draw.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Robot time since the first joint state (s).
    pub t_s: f64,
    /// Canonical joint positions (robot.yaml order; a joint the bag lacks stays at its default).
    pub joints: Vec<f64>,
    /// `None`: the renderer keeps the model's stand pose for the base ([`BaseSource::Upright`]).
    pub base: Option<BasePose>,
}

/// The poses of one recorded run, each list in stamp order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Recording {
    /// (stamp s, canonical positions).
    pub joint_states: Vec<(f64, Vec<f64>)>,
    pub odom: Vec<(f64, BasePose)>,
    /// (stamp s, IMU orientation `[w, x, y, z]`).
    pub imu: Vec<(f64, [f64; 4])>,
}

/// Canonical positions from a joint state: each named joint's value where it is finite, every
/// other joint as in `previous` (the last state, or the defaults before the first): a NaN
/// or a missing joint holds its last known value instead of jumping.
pub fn joint_positions(robot: &Robot, previous: &[f64], js: &JointState) -> Vec<f64> {
    let mut q = previous.to_vec();
    for (name, &value) in js.name.iter().zip(&js.position) {
        if let (Some(i), true) = (robot.joint_index(name), value.is_finite()) {
            q[i] = value;
        }
    }
    q
}

/// The last entry stamped at or before `t` (the first if `t` is earlier than all).
fn at<T>(rows: &[(f64, T)], t: f64) -> Option<&T> {
    let after = rows.partition_point(|(s, _)| *s <= t);
    rows.get(after.saturating_sub(1)).map(|(_, v)| v)
}

impl Recording {
    /// Gathers the run under `namespace` from a bag: joint values by name against robot.yaml
    /// ([`joint_positions`]); base poses and IMU orientations only finite and of unit norm.
    pub fn read(bag: &Path, robot: &Robot, namespace: &str) -> Result<Self, RenderInputError> {
        let reader = BagReader::open(bag)?;
        let ns = namespace.trim_end_matches('/');
        let [joint_states, odom, imu] = ["joint_states", "sim/odom", "imu/data"].map(|t| format!("{ns}/{t}"));
        let mut recording = Recording::default();
        let mut latest = robot.default_positions();
        for m in reader.messages()? {
            let m = m?;
            let topic = m.topic.name.as_str();
            if topic == joint_states {
                let js: JointState = m.decode()?;
                latest = joint_positions(robot, &latest, &js);
                recording.joint_states.push((js.header.stamp.as_secs_f64(), latest.clone()));
            } else if topic == odom {
                let o: Odometry = m.decode()?;
                let (p, q) = (&o.pose.pose.position, &o.pose.pose.orientation);
                let position_m = [p.x, p.y, p.z];
                if let (true, Some(q)) = (position_m.iter().all(|v| v.is_finite()), l04_math::unit_quaternion_wxyz([q.w, q.x, q.y, q.z])) {
                    recording.odom.push((o.header.stamp.as_secs_f64(), BasePose { position_m, quat_wxyz: [q.w, q.i, q.j, q.k] }));
                }
            } else if topic == imu {
                let i: Imu = m.decode()?;
                let q = &i.orientation;
                if let Some(q) = l04_math::unit_quaternion_wxyz([q.w, q.x, q.y, q.z]) {
                    recording.imu.push((i.header.stamp.as_secs_f64(), [q.w, q.i, q.j, q.k]));
                }
            }
        }
        if recording.joint_states.is_empty() {
            return Err(RenderInputError::NoJointStates { bag: bag.display().to_string(), topic: joint_states });
        }
        // The bag is in receive order; a frame looks up by stamp.
        recording.joint_states.sort_by(|a, b| a.0.total_cmp(&b.0));
        recording.odom.sort_by(|a, b| a.0.total_cmp(&b.0));
        recording.imu.sort_by(|a, b| a.0.total_cmp(&b.0));
        Ok(recording)
    }

    pub fn base_source(&self) -> BaseSource {
        match (self.odom.is_empty(), self.imu.is_empty()) {
            (false, _) => BaseSource::SimOdom,
            (true, false) => BaseSource::ImuOrientation,
            (true, true) => BaseSource::Upright,
        }
    }

    /// Robot time from the first to the last joint state (s).
    pub fn duration_s(&self) -> f64 {
        match (self.joint_states.first(), self.joint_states.last()) {
            (Some(a), Some(b)) => b.0 - a.0,
            _ => 0.0,
        }
    }

    /// Frames every 1/`fps` s of robot time from `start_s` (after the first joint state) for
    /// `duration_s` (to the end when `None`), each with the latest sample at or before it.
    /// `stand_base` places the base when only the IMU's orientation is known.
    pub fn frames(&self, fps: f64, start_s: f64, duration_s: Option<f64>, stand_base: BasePose) -> Result<Vec<Frame>, RenderInputError> {
        if !(fps.is_finite() && fps > 0.0 && fps <= 1000.0) {
            return Err(RenderInputError::Fps(fps));
        }
        let Some(&(t0, _)) = self.joint_states.first() else { return Ok(Vec::new()) };
        let start = start_s.max(0.0);
        let end = duration_s.map_or(self.duration_s(), |d| (start + d.max(0.0)).min(self.duration_s()));
        if start > end {
            return Ok(Vec::new());
        }
        // The nudge keeps a window of exactly n frame periods at n + 1 frames despite rounding.
        let count = ((end - start) * fps + 1e-6).floor() as usize + 1;
        let source = self.base_source();
        Ok((0..count)
            .map(|k| {
                let t_s = start + k as f64 / fps;
                let stamp = t0 + t_s;
                let joints = at(&self.joint_states, stamp).cloned().unwrap_or_default();
                let base = match source {
                    BaseSource::SimOdom => at(&self.odom, stamp).copied(),
                    BaseSource::ImuOrientation => at(&self.imu, stamp).map(|&q| BasePose { quat_wxyz: q, ..stand_base }),
                    BaseSource::Upright => None,
                };
                Frame { t_s, joints, base }
            })
            .collect())
    }
}

/// `count` indices spread evenly over `0..len`, first and last included (a contact sheet).
pub fn evenly_spaced(len: usize, count: usize) -> Vec<usize> {
    match (len, count) {
        (0, _) | (_, 0) => Vec::new(),
        (_, 1) => vec![0],
        _ if count >= len => (0..len).collect(),
        _ => (0..count).map(|k| (k * (len - 1) + (count - 1) / 2) / (count - 1)).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const STAND: BasePose = BasePose { position_m: [0.0, 0.0, 0.85], quat_wxyz: [1.0, 0.0, 0.0, 0.0] };

    fn pose(x: f64) -> BasePose {
        BasePose { position_m: [x, 0.0, 0.8], quat_wxyz: [1.0, 0.0, 0.0, 0.0] }
    }

    #[test]
    fn a_frame_takes_the_latest_sample_at_or_before_its_time() {
        // Stamps and frame times exact in binary (eighths of a second), so "at or before" is
        // tested at its boundary, not blurred by rounding.
        let r = Recording {
            joint_states: (0..=8).map(|k| (100.0 + 0.125 * k as f64, vec![k as f64])).collect(),
            odom: vec![(100.0, pose(0.0)), (100.5, pose(0.5)), (100.875, pose(0.875))],
            imu: Vec::new(),
        };
        let frames = r.frames(4.0, 0.0, None, STAND).unwrap();
        assert_eq!(frames.iter().map(|f| f.t_s).collect::<Vec<_>>(), [0.0, 0.25, 0.5, 0.75, 1.0]);
        assert_eq!(frames.iter().map(|f| f.joints[0]).collect::<Vec<_>>(), [0.0, 2.0, 4.0, 6.0, 8.0]);
        // Odometry between frames: each frame the latest at or before it (0.5 at 0.5 and 0.75).
        assert_eq!(frames.iter().map(|f| f.base.unwrap().position_m[0]).collect::<Vec<_>>(), [0.0, 0.0, 0.5, 0.5, 0.875]);
        assert_eq!(r.base_source(), BaseSource::SimOdom);
    }

    #[test]
    fn a_nan_or_a_missing_joint_holds_its_last_value_and_unknown_names_are_ignored() {
        let params = l04_params::Params::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params")).unwrap();
        let robot = &params.robot;
        let (a, b) = (robot.joint_index("hip_pitch_l").unwrap(), robot.joint_index("hip_pitch_r").unwrap());
        let js = |names: &[&str], position: &[f64]| JointState {
            name: names.iter().map(|n| n.to_string()).collect(),
            position: position.to_vec(),
            ..JointState::default()
        };
        let first = joint_positions(robot, &robot.default_positions(), &js(&["hip_pitch_l", "hip_pitch_r", "no_such_joint"], &[0.2, -0.1, 9.0]));
        assert_eq!((first[a], first[b]), (0.2, -0.1));
        let mut expected = robot.default_positions();
        (expected[a], expected[b]) = (0.2, -0.1);
        assert_eq!(first, expected, "the unknown name changed nothing");
        let second = joint_positions(robot, &first, &js(&["hip_pitch_l"], &[f64::NAN]));
        assert_eq!(second, first, "NaN and the missing hip_pitch_r hold their last values");
    }

    #[test]
    fn without_odometry_the_base_is_held_at_stand_height_with_the_imu_tilt() {
        let tilt = [0.9950, 0.0998, 0.0, 0.0];
        let r = Recording { joint_states: vec![(5.0, vec![0.1]), (6.0, vec![0.2])], odom: Vec::new(), imu: vec![(5.0, tilt)] };
        let frames = r.frames(1.0, 0.0, None, STAND).unwrap();
        assert_eq!(frames.len(), 2);
        assert_eq!(frames[1].base, Some(BasePose { position_m: STAND.position_m, quat_wxyz: tilt }));
        assert_eq!(r.base_source(), BaseSource::ImuOrientation);
        let bare = Recording { imu: Vec::new(), ..r };
        assert_eq!(bare.frames(1.0, 0.0, None, STAND).unwrap()[0].base, None);
    }

    #[test]
    fn a_window_and_a_bad_rate_are_honoured() {
        let r = Recording { joint_states: (0..=100).map(|k| (0.01 * k as f64, vec![0.0])).collect(), ..Recording::default() };
        assert_eq!(r.frames(10.0, 0.5, Some(0.2), STAND).unwrap().iter().map(|f| (f.t_s * 10.0).round()).collect::<Vec<_>>(), [5.0, 6.0, 7.0]);
        assert!(r.frames(10.0, 2.0, None, STAND).unwrap().is_empty(), "a start past the end renders nothing");
        for bad in [0.0, -1.0, f64::NAN, 5000.0] {
            assert!(matches!(r.frames(bad, 0.0, None, STAND), Err(RenderInputError::Fps(_))));
        }
    }

    #[test]
    fn a_contact_sheet_spreads_its_picks_over_the_whole_run() {
        assert_eq!(evenly_spaced(100, 5), [0, 25, 50, 74, 99]);
        assert_eq!(evenly_spaced(3, 8), [0, 1, 2]);
        assert_eq!(evenly_spaced(10, 1), [0]);
        assert!(evenly_spaced(0, 4).is_empty());
    }
}
