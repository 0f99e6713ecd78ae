//! Offline policy replay (`l04 bag replay-policy BAG MODEL`): a recorded run's inputs go
//! through a [`PolicyNode`] again, in the order the recorder received them, and each answer
//! is compared with the recorded `/policy/action` of the same gait tick — the check that the
//! onboard computer ran what the model says. In sim the answers are equal bit for bit; on a
//! real log the report gives the largest difference.
//!
//! The inputs of a step are chosen as the live node chooses them ([`RecentInputs`]): the
//! joint state and IMU sample stamped with the gait state's stamp, else the newest received
//! before it. A command or mode change is applied when it was received; a
//! cmd_vel that reached the live node in the same wake-up as a gait state, but was recorded
//! after it, shows up as a difference: the check reports it rather than hides it.

use std::collections::BTreeMap;

use l04_math::ACTION_SIZE;
use l04_msgs::geometry_msgs::Twist;
use l04_msgs::l04_msgs::{GaitState, PolicyAction};
use l04_msgs::sensor_msgs::{Imu, JointState};

use crate::{PolicyNode, RecentInputs};

/// One recorded message the replay reads, in receive order.
#[derive(Clone, Debug)]
pub enum Recorded {
    JointState(JointState),
    Imu(Imu),
    Command(Twist),
    Gait(GaitState),
    Action(PolicyAction),
}

/// A step whose replayed answer differs from the recorded one (or exists on one side only).
#[derive(Clone, Debug, PartialEq)]
pub struct Difference {
    pub gait_tick: u64,
    pub recorded: Option<[f64; ACTION_SIZE]>,
    /// The replayed action, or why the replay published nothing.
    pub replayed: Result<[f64; ACTION_SIZE], String>,
}

/// What a replay found.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReplayReport {
    /// Gait states replayed (policy steps).
    pub steps: usize,
    /// Steps with a recorded action and a replayed one.
    pub compared: usize,
    /// Of those, equal bit for bit.
    pub identical: usize,
    /// Largest |recorded − replayed| over the compared steps' elements.
    pub max_abs_difference: f64,
    /// Steps both sides skipped (no recorded action, the replay refused too).
    pub skipped_both: usize,
    /// Every step not identical, in tick order.
    pub differences: Vec<Difference>,
}

impl ReplayReport {
    /// Every step answered identically (or skipped on both sides), and there was one.
    pub fn bit_identical(&self) -> bool {
        self.compared > 0 && self.differences.is_empty()
    }

    /// Every compared step within `tolerance`, and none answered on one side only.
    pub fn within(&self, tolerance: f64) -> bool {
        self.compared > 0 && self.max_abs_difference <= tolerance && self.differences.iter().all(|d| d.recorded.is_some() && d.replayed.is_ok())
    }
}

/// The replay: feed it the recorded `/policy/action`s first (each carries the command
/// its step observed: a `/cmd_vel` reaches the node and the recorder at different moments
/// of a lockstep run, so the command cannot be re-derived from the recorded cmd_vels bit for
/// bit), then the other recorded messages in receive order, then [`finish`](Self::finish).
pub struct Replay {
    node: PolicyNode,
    inputs: RecentInputs,
    /// Gait states whose own joint state or IMU sample is not in yet (the recorder may
    /// receive a step's gait state before its samples: different publishers).
    waiting: std::collections::VecDeque<GaitState>,
    last_gait_s: f64,
    replayed: BTreeMap<u64, Result<[f64; ACTION_SIZE], String>>,
    recorded: BTreeMap<u64, PolicyAction>,
}

impl Replay {
    pub fn new(node: PolicyNode) -> Self {
        Self { node, inputs: RecentInputs::default(), waiting: Default::default(), last_gait_s: 0.0, replayed: BTreeMap::new(), recorded: BTreeMap::new() }
    }

    pub fn feed(&mut self, message: Recorded) {
        match message {
            Recorded::JointState(js) => {
                self.inputs.push_joint_state(js);
                self.run_ready();
            }
            Recorded::Imu(imu) => {
                self.inputs.push_imu(&imu);
                self.run_ready();
            }
            Recorded::Command(twist) => {
                self.node.set_command(&twist, self.last_gait_s);
            }
            Recorded::Gait(gait) => {
                self.waiting.push_back(gait);
                self.run_ready();
            }
            Recorded::Action(action) => {
                self.recorded.insert(action.gait_tick, action);
            }
        }
    }

    /// Runs the waiting steps whose inputs have arrived (as the live node waits for them).
    fn run_ready(&mut self) {
        while let Some(gait) = self.waiting.front() {
            if !self.inputs.ready(gait.header.stamp.as_secs_f64()) {
                return;
            }
            let gait = self.waiting.pop_front().expect("front");
            self.step(&gait);
        }
    }

    fn step(&mut self, gait: &GaitState) {
        let stamp_s = gait.header.stamp.as_secs_f64();
        self.last_gait_s = stamp_s;
        if let Some(recorded) = self.recorded.get(&gait.tick) {
            self.node.hold_command(recorded.command, stamp_s);
        }
        let (joint, imu) = self.inputs.for_step(stamp_s);
        let answer = self.node.step(gait, joint, imu).map(|a| a.action).map_err(|skip| skip.to_string());
        self.replayed.insert(gait.tick, answer);
    }

    /// The steps still waiting run with what arrived (the live node's timeout), then the report.
    pub fn finish(mut self) -> ReplayReport {
        while let Some(gait) = self.waiting.pop_front() {
            self.step(&gait);
        }
        self.report()
    }

    fn report(&self) -> ReplayReport {
        let recorded = self.recorded.iter().map(|(tick, a)| (*tick, a.action)).collect();
        compare(&recorded, &self.replayed)
    }
}

/// Pairs the recorded and replayed answers by gait tick.
pub fn compare(recorded: &BTreeMap<u64, [f64; ACTION_SIZE]>, replayed: &BTreeMap<u64, Result<[f64; ACTION_SIZE], String>>) -> ReplayReport {
    let mut report = ReplayReport { steps: replayed.len(), ..ReplayReport::default() };
    let ticks: std::collections::BTreeSet<u64> = recorded.keys().chain(replayed.keys()).copied().collect();
    for tick in ticks {
        let rec = recorded.get(&tick).copied();
        let rep = replayed.get(&tick).cloned().unwrap_or_else(|| Err("no gait state recorded for this tick".to_owned()));
        match (rec, &rep) {
            (Some(a), Ok(b)) => {
                report.compared += 1;
                let worst = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
                report.max_abs_difference = report.max_abs_difference.max(worst);
                if a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()) {
                    report.identical += 1;
                    continue;
                }
            }
            (None, Err(_)) => {
                report.skipped_both += 1;
                continue;
            }
            _ => {}
        }
        report.differences.push(Difference { gait_tick: tick, recorded: rec, replayed: rep });
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map<V: Clone>(items: &[(u64, V)]) -> BTreeMap<u64, V> {
        items.iter().cloned().collect()
    }

    #[test]
    fn equal_answers_are_identical_and_any_bit_is_a_difference() {
        let a: [f64; ACTION_SIZE] = [0.01, -0.02, 0.0, 0.03, 0.04, 0.1];
        let mut b = a;
        b[5] = f64::from_bits(a[5].to_bits() + 1);
        let report = compare(&map(&[(25, a), (50, a)]), &map(&[(25, Ok(a)), (50, Ok(b))]));
        assert_eq!((report.steps, report.compared, report.identical), (2, 2, 1));
        assert!(!report.bit_identical());
        assert_eq!(report.differences.len(), 1);
        assert_eq!(report.differences[0].gait_tick, 50);
        assert!(report.max_abs_difference > 0.0 && report.max_abs_difference < 1e-15);
        assert!(report.within(1e-12) && !report.within(0.0));
    }

    #[test]
    fn an_answer_on_one_side_only_is_a_difference_and_skips_on_both_are_not() {
        let a = [0.0; ACTION_SIZE];
        let report = compare(&map(&[(25, a), (75, a)]), &map(&[(25, Err("no IMU sample yet".into())), (50, Ok(a)), (100, Err("stale".into()))]));
        assert_eq!((report.compared, report.identical, report.skipped_both), (0, 0, 1));
        let ticks: Vec<u64> = report.differences.iter().map(|d| d.gait_tick).collect();
        assert_eq!(ticks, [25, 50, 75], "recorded but refused, replayed but not recorded, recorded without a gait state");
        assert!(!report.within(1.0));
        // Nothing compared is not a pass.
        assert!(!compare(&BTreeMap::new(), &BTreeMap::new()).bit_identical());
    }
}
