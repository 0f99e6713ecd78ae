//! The gait node's runtime around [`GaitNode`]: its publishers, the policy's actions, the
//! wait for a due action, `/diagnostics`. Shared by the `gait` binary and the composed chain.

use std::time::{Duration, Instant};

use l04_msgs::geometry_msgs::Twist;
use l04_msgs::l04_msgs::{ControlMode, GaitState, JointTargets, PolicyAction};
use l04_msgs::sensor_msgs::{Imu, JointState};
use l04_params::Params;
use l04_ros::offload::OBSERVER_POOL;
use l04_ros::{Diagnostics, LatencyHistogram, Level, LoopStats, NodeShell, ShellError, tick_slot, topics};
use l04_ros::{Offload, Outlet, Subscription};

use crate::standby::Standby;
use crate::{GaitNode, GaitNodeParams};

/// Policy actions: applied, dropped (late or not finite), missing (none in time), and of
/// the missing ones those the standby answered.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ActionCounts {
    pub applied: u64,
    pub dropped: u64,
    pub missing: u64,
    pub standby: u64,
}

pub struct GaitRuntime {
    pub gait: GaitNode,
    /// gait's copy of the policy (gait_node.yaml `standby`).
    pub standby: Option<Standby>,
    /// The policy node's last applied action (its step), for the standby's comparison.
    last_policy_action: Option<(u64, [f64; 6])>,
    targets_pub: Outlet<JointTargets>,
    state_pub: Outlet<GaitState>,
    diagnostics: Diagnostics,
    action_sub: Subscription<PolicyAction>,
    /// The asked velocity, for the reset rule (which foot swings first).
    cmd_sub: Subscription<Twist>,
    expect_policy: bool,
    action_wait: Duration,
    hz: u32,
    targets: JointTargets,
    stats: LoopStats,
    pub actions: ActionCounts,
    /// Steps the standby could not answer (stale or missing inputs, a non-finite output).
    standby_skipped: u64,
    /// `actions.missing` at the last /diagnostics.
    missing_reported: u64,
    /// Wait for the policy's answer to every step, standing too ([`pace_every_step`](Self::pace_every_step)).
    pace_standing: bool,
    /// The newest step the policy answered (applied or not).
    answered_step: Option<u64>,
    /// A standing step went unanswered within `action_wait_s`: no waiting until an answer comes.
    standing_unanswered: bool,
    /// The last policy step gait published, and when its tick started here.
    step_started: Option<(u64, Instant)>,
    /// The policy's round trip as gait sees it: from the start of a step's tick (its joint
    /// state in hand, `gait/state` about to go out) to the policy's action for that step
    /// applied (its observation, inference and two hops included).
    pub policy_round_trip: LatencyHistogram,
}

impl GaitRuntime {
    /// Times an offloaded publish waited for its pool ([`Outlet::pool_waits`]).
    pub fn observer_pool_waits(&self) -> u64 {
        self.targets_pub.pool_waits() + self.state_pub.pool_waits()
    }

    /// Publishers and the `policy/action` subscription on `shell` (its poll wakes the wait
    /// for a due action); `standby` runs beside the policy node when given.
    pub fn new(shell: &mut NodeShell, params: &Params, cfg: &GaitNodeParams, standby: Option<Standby>, offload: Option<&Offload>) -> Result<Self, ShellError> {
        Ok(Self {
            gait: GaitNode::new(params, cfg),
            standby,
            last_policy_action: None,
            targets_pub: Outlet::new(shell.advertise(&topics::JOINT_TARGETS)?, offload, OBSERVER_POOL),
            state_pub: Outlet::new(shell.advertise(&topics::GAIT_STATE)?, offload, OBSERVER_POOL),
            diagnostics: shell.diagnostics("l04/gait")?,
            action_sub: shell.subscribe(&topics::POLICY_ACTION)?,
            cmd_sub: shell.subscribe(&topics::CMD_VEL)?,
            expect_policy: cfg.expect_policy,
            action_wait: Duration::from_secs_f64(cfg.action_wait_s.max(0.0)),
            hz: params.gait.params.rates.hardware_hz,
            targets: JointTargets::default(),
            stats: LoopStats::new(Duration::from_micros(200)),
            actions: ActionCounts::default(),
            missing_reported: 0,
            standby_skipped: 0,
            pace_standing: false,
            answered_step: None,
            standing_unanswered: false,
            step_started: None,
            policy_round_trip: LatencyHistogram::new(100_000),
        })
    }

    /// Lockstep with the hardware in this thread (`fake_hw --chain`): also wait for the
    /// policy's answer to each standing step. Behind the topics the hardware's own pace keeps
    /// the policy in step while standing; in-process the simulator runs ~10× real time and
    /// would leave the policy observing steps late (its inputs overwritten), so its state at
    /// the walk would depend on the machine.
    pub fn pace_every_step(&mut self) {
        self.pace_standing = true;
    }

    /// pd's mode (`/l04/mode`), for the gait and the standby.
    pub fn on_mode(&mut self, mode: &ControlMode) {
        self.gait.on_mode(mode);
        if let Some(s) = &mut self.standby {
            s.on_mode(mode.mode);
        }
    }

    /// The base-frame IMU sample (`imu/data`), for the standby.
    pub fn push_imu(&mut self, imu: &Imu) {
        if let Some(s) = &mut self.standby {
            s.push_imu(imu);
        }
    }

    /// Applies every waiting policy action, and notes the latest velocity command.
    pub fn take_actions(&mut self) {
        for t in self.cmd_sub.messages() {
            self.gait.set_command([t.linear.x, t.linear.y, t.angular.z]);
            if let Some(s) = &mut self.standby {
                s.set_command(&t);
            }
        }
        for a in self.action_sub.messages() {
            self.answered_step = self.answered_step.max(Some(a.gait_tick));
            self.standing_unanswered = false;
            let missed = self.gait.policy_missed();
            if self.gait.apply_action(a.gait_tick, a.action, a.command) {
                if let Some((_, at)) = self.step_started.filter(|(step, _)| *step == a.gait_tick) {
                    self.policy_round_trip.record(at.elapsed());
                    self.step_started = None;
                }
                self.last_policy_action = Some((a.gait_tick, a.action));
                if let Some(s) = &mut self.standby {
                    s.compare(a.gait_tick, &a.action);
                }
                self.actions.applied += 1;
                if missed {
                    tracing::info!(step = a.gait_tick, missing = self.actions.missing, "the policy answers again");
                }
            } else {
                self.actions.dropped += 1;
            }
        }
    }

    /// [`pace_every_step`](Self::pace_every_step): the tick after a standing step waits for
    /// the policy's answer to it (not applied: standing, the policy has no say).
    fn await_standing_answer(&mut self, shell: &mut NodeShell, tick: u64, started: Instant) {
        let Some(step) = self.gait.last_step_tick().filter(|t| t + 1 == tick) else { return };
        let unanswered = |rt: &Self| rt.answered_step.is_none_or(|a| a < step);
        if self.standing_unanswered || !unanswered(self) {
            return;
        }
        let deadline = started + self.action_wait;
        self.take_actions();
        while unanswered(self) && Instant::now() < deadline && shell.running() {
            shell.wait(deadline.saturating_duration_since(Instant::now()));
            self.take_actions();
        }
        if unanswered(self) {
            self.standing_unanswered = true;
            tracing::info!(step, "no policy answer to a standing step within action_wait_s: not waiting for one until the policy answers");
        }
    }

    /// One hardware tick: the due action (waited for on `shell`'s poll), the feedforward, IK
    /// and filter; publishes `joint_targets` (and `gait/state` on policy steps).
    pub fn on_joint_state(&mut self, shell: &mut NodeShell, state: &JointState) -> &JointTargets {
        let started = Instant::now();
        let tick = tick_slot(&state.header.stamp, self.hz);
        // The tick after a policy step: its action is due (lockstep: wait for it, so every
        // run applies it on the same tick). After a miss nothing is waited for until the
        // policy answers again (GaitNode::policy_missed).
        if let Some(step) = self.gait.awaiting_action().filter(|t| self.expect_policy && t + 1 == tick) {
            let wait = if self.gait.policy_missed() { Duration::ZERO } else { self.action_wait };
            let deadline = started + wait;
            self.take_actions();
            while self.gait.awaiting_action().is_some() && Instant::now() < deadline && shell.running() {
                shell.wait(deadline.saturating_duration_since(Instant::now()));
                self.take_actions();
            }
            let standby = self.answer_standby();
            if self.gait.awaiting_action().is_some() {
                // No answer in time (stale sensors, a non-finite step, a dead or starved
                // policy): the standby's answer, else the prior (with its stride), until the
                // policy answers again.
                let first_miss = !self.gait.policy_missed();
                let by_standby = standby.is_some_and(|(command, action)| self.gait.apply_standby(step, action, command));
                if first_miss {
                    tracing::warn!(
                        step,
                        missing = self.actions.missing + 1,
                        "no policy action within action_wait_s ({:.4} s): {} until the policy answers",
                        wait.as_secs_f64(),
                        if by_standby { "gait's standby copy of the policy steps on" } else { "the prior steps on alone" }
                    );
                }
                self.actions.missing += 1;
                self.actions.standby += u64::from(by_standby);
                if !by_standby {
                    self.gait.fall_back();
                }
            }
        } else {
            if self.pace_standing && self.expect_policy {
                self.await_standing_answer(shell, tick, started);
            }
            // Standing (nothing awaited): the standby still follows every step.
            self.answer_standby();
        }
        let stamp_s = state.header.stamp.as_secs_f64();
        let gait_state = self.gait.on_tick(tick, stamp_s, &mut self.targets);
        self.targets_pub.send(&self.targets);
        if let Some(s) = gait_state {
            self.step_started = Some((s.tick, started));
            if let Some(standby) = &mut self.standby {
                standby.note_step(&s, state);
            }
            self.state_pub.send(&s);
        }
        self.stats.record(stamp_s, started.elapsed());
        if tick.is_multiple_of(u64::from(self.hz)) {
            // Warn for a second with missed actions (the totals stay in the values).
            let missed = self.actions.missing > self.missing_reported;
            self.missing_reported = self.actions.missing;
            let level = if self.gait.ik_clamped > 0 || missed { Level::Warn } else { Level::Ok };
            let message = match (self.gait.walking(), self.gait.policy_missed(), self.standby.is_some()) {
                (true, false, _) => "stepping",
                (true, true, true) => "stepping on gait's standby policy: no policy action",
                (true, true, false) => "stepping on the prior alone: no policy action",
                (false, ..) => "standing",
            };
            let (standby, difference) = match &mut self.standby {
                Some(s) => (s.model_file().display().to_string(), format!("{:.2e}", s.take_difference())),
                None => ("off".to_owned(), "-".to_owned()),
            };
            let a = self.actions;
            self.diagnostics.publish(
                state.header.stamp,
                level,
                message,
                &self.stats.summary(),
                &[
                    ("phase", format!("{:.3}", self.gait.feedforward().phase())),
                    ("ik_clamped", self.gait.ik_clamped.to_string()),
                    ("policy_actions_applied", a.applied.to_string()),
                    ("policy_actions_dropped", a.dropped.to_string()),
                    ("policy_actions_missing", a.missing.to_string()),
                    ("policy_actions_by_standby", a.standby.to_string()),
                    ("standby", standby),
                    // Over the last second: the same model on the same inputs agrees to rounding.
                    ("standby_max_difference_m", difference),
                    ("standby_skipped", self.standby_skipped.to_string()),
                ],
            );
        }
        &self.targets
    }

    /// The standby's answer to the latest step (once per step: its command and residual),
    /// compared with the policy node's if that came first.
    fn answer_standby(&mut self) -> Option<([f64; 3], [f64; 6])> {
        let standby = self.standby.as_mut()?;
        match standby.answer()? {
            Ok(a) => {
                let answer = (a.command, a.action);
                if let Some((tick, action)) = self.last_policy_action {
                    standby.compare(tick, &action);
                }
                Some(answer)
            }
            Err(skip) => {
                self.standby_skipped += 1;
                if self.standby_skipped.is_power_of_two() {
                    tracing::warn!(skipped = self.standby_skipped, "the standby policy skipped a step: {skip}");
                }
                None
            }
        }
    }
}
