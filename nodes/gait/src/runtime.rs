//! The gait node's runtime around [`GaitNode`]: its publishers, the policy's actions, the
//! wait for a due action, `/diagnostics`. Shared by the `gait` binary and the composed chain.

use std::time::{Duration, Instant};

use l04_msgs::geometry_msgs::Twist;
use l04_msgs::l04_msgs::{GaitState, JointTargets, PolicyAction};
use l04_msgs::sensor_msgs::JointState;
use l04_params::Params;
use l04_ros::{Diagnostics, Level, LoopStats, NodeShell, ShellError, qos, tick_slot};
use l04_ros::{Publisher, Subscription};

use crate::{GaitNode, GaitNodeParams};

/// Policy actions: applied, dropped (late or not finite), missing (none in time).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ActionCounts {
    pub applied: u64,
    pub dropped: u64,
    pub missing: u64,
}

pub struct GaitRuntime {
    pub gait: GaitNode,
    targets_pub: Publisher<JointTargets>,
    state_pub: Publisher<GaitState>,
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
    /// `actions.missing` at the last /diagnostics.
    missing_reported: u64,
}

impl GaitRuntime {
    /// Publishers and the `policy/action` subscription on `shell` (its poll wakes the wait
    /// for a due action).
    pub fn new(shell: &mut NodeShell, params: &Params, cfg: &GaitNodeParams) -> Result<Self, ShellError> {
        Ok(Self {
            gait: GaitNode::new(params, cfg),
            targets_pub: shell.publisher("joint_targets", qos::control())?,
            state_pub: shell.publisher("gait/state", qos::control())?,
            diagnostics: shell.diagnostics("l04/gait")?,
            action_sub: shell.subscription("policy/action", qos::control())?,
            cmd_sub: shell.subscription("cmd_vel", qos::default())?,
            expect_policy: cfg.expect_policy,
            action_wait: Duration::from_secs_f64(cfg.action_wait_s.max(0.0)),
            hz: params.gait.params.rates.hardware_hz,
            targets: JointTargets::default(),
            stats: LoopStats::new(Duration::from_micros(200)),
            actions: ActionCounts::default(),
            missing_reported: 0,
        })
    }

    /// Applies every waiting policy action, and notes the latest velocity command.
    pub fn take_actions(&mut self) {
        for t in self.cmd_sub.messages() {
            self.gait.set_command([t.linear.x, t.linear.y, t.angular.z]);
        }
        for a in self.action_sub.messages() {
            let missed = self.gait.policy_missed();
            if self.gait.apply_action(a.gait_tick, a.action) {
                self.gait.set_tracked_command(a.command);
                self.actions.applied += 1;
                if missed {
                    tracing::info!(step = a.gait_tick, missing = self.actions.missing, "the policy answers again");
                }
            } else {
                self.actions.dropped += 1;
            }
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
            if self.gait.awaiting_action().is_some() {
                // No answer in time (stale sensors, a non-finite step, a dead or starved
                // policy): the prior (with its stride) until the policy answers again.
                if !self.gait.policy_missed() {
                    tracing::warn!(
                        step, missing = self.actions.missing + 1,
                        "no policy action within action_wait_s ({:.4} s): the prior steps on alone until the policy answers", wait.as_secs_f64()
                    );
                }
                self.actions.missing += 1;
                self.gait.fall_back();
            }
        }
        let stamp_s = state.header.stamp.as_secs_f64();
        let gait_state = self.gait.on_tick(tick, stamp_s, &mut self.targets);
        self.targets_pub.send(self.targets.clone());
        if let Some(s) = gait_state {
            self.state_pub.send(s);
        }
        self.stats.record(stamp_s, started.elapsed());
        if tick % u64::from(self.hz) == 0 {
            // Warn for a second with missed actions (the totals stay in the values).
            let missed = self.actions.missing > self.missing_reported;
            self.missing_reported = self.actions.missing;
            let level = if self.gait.ik_clamped > 0 || missed { Level::Warn } else { Level::Ok };
            let message = match (self.gait.walking(), self.gait.policy_missed()) {
                (true, false) => "stepping",
                (true, true) => "stepping on the prior alone: no policy action",
                (false, _) => "standing",
            };
            let a = self.actions;
            self.diagnostics.publish(state.header.stamp, level, message, &self.stats.summary(), &[
                ("phase", format!("{:.3}", self.gait.feedforward().phase())),
                ("ik_clamped", self.gait.ik_clamped.to_string()),
                ("policy_actions_applied", a.applied.to_string()),
                ("policy_actions_dropped", a.dropped.to_string()),
                ("policy_actions_missing", a.missing.to_string()),
            ]);
        }
        &self.targets
    }
}
