//! # gait — the feedforward prior, IK and filter between the policy and the PD stage
//!
//! [`GaitNode`] runs on the hardware tick: every tick it advances the phase clock by the
//! measured dt (stamp difference) and steps the 1 kHz low-pass filter; every `decimation`-th
//! tick (40 Hz) it samples the feedforward, adds the latest policy residual (zero without a
//! policy) and the prior's command terms for the command that action tracked (the stride
//! and the hip-yaw ratchet of gait.yaml: the prior is gait's, the residual the network's),
//! and solves the virtual-leg IK for the new held target. Upper-body joints hold the
//! default stance. Stepping starts when the PD stage enters walk, on a policy-step boundary
//! a fixed delay later, so lockstep runs start on the same tick every time. When pd stops
//! (STOPPING: a stand while walking, or the policy silent), gait steps on for
//! `stop_settle_s` while the command winds down (at once without a policy answering), then
//! finishes the step to its touch-down and stands: the stance, no residual.

use l04_math::{Feedforward, FeedforwardSample, FirstSwing, FootPlacement, GaitMode, LowPass, LowerBodyJoints, SeededRng, TurnLatch, VirtualLegModel};
use l04_msgs::l04_msgs::{ControlMode, GaitState, JointTargets};
use l04_params::Params;
use serde::{Deserialize, Serialize};

pub mod runtime;
pub mod standby;

/// `params/gait_node.yaml`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GaitNodeParams {
    pub seed: u64,
    pub walk_start_delay_ticks: u64,
    pub expect_policy: bool,
    pub action_wait_s: f64,
    /// A stop steps on this long before the feet come down (the policy node winds the command
    /// down meanwhile, and the body's momentum dies in stepping in place), s.
    pub stop_settle_s: f64,
    /// Without a policy answering, the feet take the prior's stride at this multiple of the
    /// command the policy last tracked ([`GaitNode::fall_back`]).
    pub fallback_stride_scale: f64,
    /// Without a policy answering, the policy's last correction of the feet's x (its
    /// residual's x) fades out linearly over this many policy steps instead of vanishing at
    /// once (0: at once).
    #[serde(default)]
    pub fallback_fade_steps: u32,
    /// With `expect_policy`: gait runs its own copy of the policy ([`standby::Standby`]) on
    /// every step, and when the policy node does not answer, applies the copy's action
    /// instead of the prior's fallback (a policy process that dies mid-walk is stopped by
    /// the policy itself, as a stand is). Off: the fallback of [`GaitNode::fall_back`].
    #[serde(default)]
    pub standby: bool,
    /// The standby's model: empty for policy.yaml's `model_file` (a launch that gives the
    /// policy node another model gives gait the same one).
    #[serde(default)]
    pub standby_model_file: String,
    /// SCHED_FIFO, CPU affinity, mlockall of the loop thread (default: none).
    #[serde(default)]
    pub realtime: l04_ros::RealtimeParams,
}

impl l04_params::NodeParams for GaitNodeParams {
    fn problems(&self, _: &l04_params::Params) -> Vec<l04_params::Problem> {
        let mut p = l04_params::Problems::default();
        p.non_negative("action_wait_s", self.action_wait_s);
        p.require(self.action_wait_s <= 1.0, "action_wait_s", "above 1 s a silent policy would stall every tick that long");
        p.non_negative("stop_settle_s", self.stop_settle_s);
        p.require(self.stop_settle_s <= 10.0, "stop_settle_s", "above 10 s a stop would not be one");
        p.non_negative("fallback_stride_scale", self.fallback_stride_scale);
        p.require(self.fallback_stride_scale <= 4.0, "fallback_stride_scale", "above 4 the stride outgrows the workspace at the commands the policy takes");
        p.require(self.fallback_fade_steps <= 40, "fallback_fade_steps", "above 40 (1 s at 40 Hz) the last step would carry a correction for a body long gone");
        p.require(self.walk_start_delay_ticks <= 100_000, "walk_start_delay_ticks", "above 100 s the walk would never seem to start");
        p.0
    }
}

const N_LOWER: usize = LowerBodyJoints::COUNT;

pub struct GaitNode {
    model: VirtualLegModel,
    params: l04_params::Gait,
    ff: Feedforward,
    filter: LowPass<N_LOWER>,
    lower_indices: [usize; N_LOWER],
    /// Lower-body slots sorted by canonical index (GaitState lists joints in canonical order).
    canonical_order: [usize; N_LOWER],
    default_canonical: Vec<f64>,
    default_lower: [f64; N_LOWER],
    held: [f64; N_LOWER],
    ff_joints: [f64; N_LOWER],
    /// The policy's residual applied (PolicyAction's `action`; zeros: none).
    residual: [f64; 6],
    /// What gait adds to the feedforward besides the residual: the command's stride and turn
    /// at the answered step's phase ([`apply_action`](Self::apply_action)), or the
    /// fallback's stride and fading correction ([`fall_back`](Self::fall_back)).
    prior_terms: [f64; 6],
    /// The policy step the applied residual answers (None: feedforward only).
    residual_tick: Option<u64>,
    /// The last policy step: its tick, phase and feedforward placement (an action re-solves it).
    last_step: Option<(u64, f64, [f64; 6])>,
    /// The velocity command the last applied action tracked (PolicyAction's `command`): the
    /// stride of the fallback without a policy ([`fall_back`](Self::fall_back)).
    tracked_command: [f64; 3],
    /// The hip-yaw ratchet's rate, decided once per step (reset while standing).
    turn: TurnLatch,
    /// Each foot's lateral lever for the stride (robot.yaml's geometry).
    foot_lever_m: f64,
    fallback_stride_scale: f64,
    fallback_fade_steps: u32,
    /// The policy's last correction of each foot's x (its residual's x) and the fallback
    /// steps it still fades over.
    fading: ([f64; 2], u32),
    /// The last awaited action did not come in time, and none has been applied since.
    policy_missed: bool,
    decimation: u64,
    start_delay: u64,
    rng: SeededRng,
    /// The reset rule (gait.yaml's `first_swing`; the trainer draws it at random).
    first_swing: FirstSwing,
    /// The velocity command asked last (`/cmd_vel`: vx, vy, wz), for the reset rule.
    command: [f64; 3],
    /// Tick at which stepping starts (set when pd enters walk).
    start_at: Option<u64>,
    /// A stop: the tick from which the feet may come down (set when pd enters stopping).
    stop_at: Option<u64>,
    stop_settle_ticks: u64,
    walking: bool,
    last: Option<(u64, f64)>,
    /// IK solves that had to clamp a target (out of the workspace).
    pub ik_clamped: u64,
}

impl GaitNode {
    pub fn new(params: &Params, cfg: &GaitNodeParams) -> Self {
        let robot = &params.robot;
        let default_lower = robot.default_lower().to_array();
        let ff = Feedforward::new(*params.gait.feedforward()).expect("validated at load");
        Self {
            model: *robot.leg_model(),
            params: params.gait.clone(),
            ff,
            filter: LowPass::new(params.gait.filter, default_lower).expect("validated at load"),
            lower_indices: *robot.lower_indices(),
            canonical_order: {
                let mut order: [usize; N_LOWER] = std::array::from_fn(|k| k);
                order.sort_by_key(|&k| robot.lower_indices()[k]);
                order
            },
            default_canonical: robot.default_positions(),
            default_lower,
            held: default_lower,
            ff_joints: default_lower,
            residual: [0.0; 6],
            prior_terms: [0.0; 6],
            residual_tick: None,
            last_step: None,
            tracked_command: [0.0; 3],
            turn: TurnLatch::default(),
            foot_lever_m: robot.leg_model().geometry().foot_lateral_offset_m(),
            fallback_stride_scale: cfg.fallback_stride_scale,
            fallback_fade_steps: cfg.fallback_fade_steps,
            fading: ([0.0; 2], 0),
            policy_missed: false,
            decimation: u64::from(params.gait.decimation),
            start_delay: cfg.walk_start_delay_ticks,
            rng: SeededRng::new(cfg.seed),
            first_swing: params.gait.feedforward().first_swing,
            command: [0.0; 3],
            start_at: None,
            stop_at: None,
            stop_settle_ticks: (cfg.stop_settle_s.max(0.0) * f64::from(params.gait.params.rates.hardware_hz)).round() as u64,
            walking: false,
            last: None,
            ik_clamped: 0,
        }
    }

    /// The same node with another reset rule than gait.yaml's (the trainer: random, as the
    /// paper trains, so the policy learns both starts whatever rule is deployed).
    pub fn with_first_swing(mut self, rule: FirstSwing) -> Self {
        self.first_swing = rule;
        self
    }

    /// The velocity command asked (`/cmd_vel`'s vx, vy, wz): the reset rule picks the first
    /// swing foot from it when stepping starts. A non-finite command is ignored.
    pub fn set_command(&mut self, command: [f64; 3]) {
        if command.iter().all(|v| v.is_finite()) {
            self.command = command;
        }
    }

    /// The foot to swing first, stepping starting now.
    fn draw_first_swing(&mut self) -> l04_math::Side {
        self.first_swing.resolve(self.command[1], self.command[2], self.rng.uniform())
    }

    /// The PD stage's mode: walk arms the start; anything else stands the gait down at once
    /// (pd no longer follows the targets, and the next walk must start from the stance).
    pub fn on_mode(&mut self, mode: &ControlMode) {
        match mode.mode {
            // A catch steps as a walk does (at the zero command the policy node keeps).
            ControlMode::WALK | ControlMode::CATCH => {
                if self.stop_at.take().is_some() && self.ff.mode() == GaitMode::Stopping {
                    // The stop is cancelled before the feet came down: stepping goes on.
                    self.ff.start(l04_math::Side::Left);
                }
                if self.start_at.is_none() && !self.walking {
                    let earliest = mode.tick + self.start_delay;
                    self.start_at = Some(earliest.div_ceil(self.decimation) * self.decimation);
                }
            }
            ControlMode::STOPPING => {
                // Not stepping yet: stand at once (gait/state says so at the next policy step).
                self.start_at = None;
                if self.walking {
                    self.stop_at.get_or_insert(mode.tick + self.stop_settle_ticks);
                }
            }
            _ if self.walking || self.start_at.is_some() || self.stop_at.is_some() => self.reset(),
            _ => {}
        }
    }

    /// Feet down and not stepping: standing (before walk starts, and after a stop).
    pub fn standing(&self) -> bool {
        !self.walking && self.start_at.is_none()
    }

    fn reset(&mut self) {
        self.ff = Feedforward::new(*self.params.feedforward()).expect("validated at load");
        self.filter.reset(self.default_lower);
        self.held = self.default_lower;
        self.residual = [0.0; 6];
        self.prior_terms = [0.0; 6];
        self.residual_tick = None;
        self.turn.reset();
        self.fading = ([0.0; 2], 0);
        self.policy_missed = false;
        self.start_at = None;
        self.stop_at = None;
        self.walking = false;
    }

    /// The policy's residual for the policy step `gait_tick` (its answer to that step's
    /// GaitState) and the velocity `command` its observation held (PolicyAction's `action`
    /// and `command`): the held target is re-solved as feedforward(that step) + residual +
    /// the prior's command terms at that step's phase (gait.yaml's `stride_gain`: each
    /// foot's x runs through its stance at the command's speed; `turn_gain`: the hip-yaw
    /// ratchet) and stays until the next step. Returns false (nothing applied) for an action
    /// that does not answer the latest step (late, or for a step this gait never had), or
    /// whose residual or command is not finite (a malformed action: the last one holds).
    pub fn apply_action(&mut self, gait_tick: u64, residual: [f64; 6], command: [f64; 3]) -> bool {
        let applied = self.apply(gait_tick, residual, command);
        if applied {
            self.policy_missed = false;
        }
        applied
    }

    /// The standby's answer for the step the policy did not answer (same checks as
    /// [`apply_action`](Self::apply_action)): applied the same way, but the policy stays
    /// missed (set here), so the runtime does not wait for it at every step.
    pub fn apply_standby(&mut self, gait_tick: u64, residual: [f64; 6], command: [f64; 3]) -> bool {
        self.policy_missed = true;
        self.apply(gait_tick, residual, command)
    }

    fn apply(&mut self, gait_tick: u64, residual: [f64; 6], command: [f64; 3]) -> bool {
        let Some((tick, phase, ff)) = self.last_step else { return false };
        // Standing, the policy (trained stepping) has no say: the stance holds.
        if tick != gait_tick || !residual.iter().chain(&command).all(|v| v.is_finite()) || !self.walking {
            return false;
        }
        let ff_params = self.params.feedforward();
        let [vx, _, wz] = command;
        let stride = ff_params.stride_at(phase, vx, wz, self.foot_lever_m);
        self.prior_terms = [stride.left, stride.right, 0.0, 0.0, 0.0, self.turn.turn_at(ff_params, phase, vx, wz)];
        self.residual = residual;
        self.residual_tick = Some(gait_tick);
        self.tracked_command = command;
        self.solve(&ff);
        true
    }

    /// The policy did not answer the latest step: its feedback goes, and the held target is
    /// re-solved from that step's feedforward plus the prior's stride (`stride_at`, as an
    /// action gets it) at `fallback_stride_scale` times the command the policy last
    /// tracked. Without a stride the feet snap under a body still moving at that speed (a
    /// policy killed at 0.3 m/s: 0 of 16 stops held); at the tracked speed's own stride too
    /// (0/16); twice it lands the last step about where the body can be caught (11/16;
    /// benchmark `--only "policy lost"`, docs/log). Zero at a zero command or with no stride
    /// in the prior. The policy's last correction of the feet's x fades out over
    /// `fallback_fade_steps` (dropped at once, the feet jumped: in place 14/16 held, faded
    /// over 4 steps 16/16; its y, z and yaw corrections held or faded: worse, docs/log).
    pub fn fall_back(&mut self) {
        self.policy_missed = true;
        if self.residual_tick.is_some() {
            self.fading = ([self.residual[0], self.residual[1]], self.fallback_fade_steps);
        }
        self.residual = [0.0; 6];
        self.prior_terms = [0.0; 6];
        self.residual_tick = None;
        if let Some((_, phase, ff)) = self.last_step {
            if self.walking {
                let [vx, _, wz] = self.tracked_command.map(|v| v * self.fallback_stride_scale);
                let stride = self.params.feedforward().stride_at(phase, vx, wz, self.foot_lever_m);
                let (correction, left) = &mut self.fading;
                let share = if self.fallback_fade_steps == 0 { 0.0 } else { f64::from(*left) / f64::from(self.fallback_fade_steps) };
                *left = left.saturating_sub(1);
                self.prior_terms[0] = stride.left + share * correction[0];
                self.prior_terms[1] = stride.right + share * correction[1];
            }
            self.solve(&ff);
        }
    }

    /// The policy step whose action is still awaited (the latest step, none applied yet).
    /// None while standing: the policy has no say then ([`apply_action`](Self::apply_action)
    /// refuses), so nothing is waited for (a lockstep runtime waiting each step would fall
    /// behind the hardware and leave pd stale targets at the walk).
    pub fn awaiting_action(&self) -> Option<u64> {
        self.last_step.map(|(t, _, _)| t).filter(|t| self.walking && self.residual_tick != Some(*t))
    }

    /// The tick of the last policy step (its `gait/state`), walking or standing.
    pub fn last_step_tick(&self) -> Option<u64> {
        self.last_step.map(|(t, _, _)| t)
    }

    /// The policy missed a step ([`fall_back`](Self::fall_back)) and has not answered since
    /// (cleared by an applied action and by the next walk). A runtime waits for actions only
    /// while this is false: a dead policy costs one wait, not one per step (in lockstep the
    /// whole simulation would crawl), and a late answer is still applied when it comes.
    pub fn policy_missed(&self) -> bool {
        self.policy_missed
    }

    pub fn walking(&self) -> bool {
        self.walking
    }

    /// The held target before the filter: IK(feedforward + (residual + the prior's command
    /// terms)) of the last policy step (the paper's commanded virtual legs).
    pub fn commanded(&self) -> l04_math::LowerBodyJoints {
        l04_math::LowerBodyJoints::from_array(self.held)
    }

    pub fn feedforward(&self) -> &Feedforward {
        &self.ff
    }

    /// One hardware tick. Fills `targets` (all canonical joints); returns the gait state on
    /// policy steps. A repeated tick (a re-offered sample) republishes without advancing.
    pub fn on_tick(&mut self, tick: u64, stamp_s: f64, targets: &mut JointTargets) -> Option<GaitState> {
        let repeated = self.last.is_some_and(|(t, _)| t == tick);
        let mut state = None;
        if !repeated {
            let dt = self.last.map_or(0.0, |(_, s)| (stamp_s - s).clamp(0.0, 0.1));
            self.last = Some((tick, stamp_s));
            if self.start_at.is_some_and(|s| tick >= s) {
                self.start_at = None;
                self.walking = true;
                self.policy_missed = false;
                let first = self.draw_first_swing();
                self.ff.start(first);
            }
            if self.stop_at.is_some_and(|t| tick >= t || self.residual_tick.is_none()) {
                // The settle is over, or no policy balances the steps: down at the next touch-down.
                self.ff.request_stop();
            }
            let sample = self.ff.step(dt);
            if self.stop_at.is_some() && sample.mode == GaitMode::Standing {
                self.stop_at = None;
                self.walking = false;
                self.residual = [0.0; 6];
                self.prior_terms = [0.0; 6];
                self.residual_tick = None;
            }
            if tick.is_multiple_of(self.decimation) {
                state = Some(self.policy_step(tick, stamp_s, &sample));
            }
            self.filter.step(&self.held);
        }
        targets.tick = tick;
        targets.header.stamp = l04_ros::stamp(stamp_s);
        if targets.position.len() != self.default_canonical.len() {
            targets.position = self.default_canonical.clone();
        }
        for (&i, &v) in self.lower_indices.iter().zip(self.filter.output()) {
            targets.position[i] = v;
        }
        state
    }

    fn policy_step(&mut self, tick: u64, stamp_s: f64, sample: &FeedforwardSample) -> GaitState {
        let ff = sample.placement.to_array();
        // Feedforward alone (observed by the policy) and feedforward + residual (commanded).
        if let Ok(ik) = self.model.inverse(&sample.placement) {
            self.ff_joints = ik.joints.to_array();
        }
        let (applied, applied_tick) = (self.residual, self.residual_tick.unwrap_or(0));
        if sample.mode == GaitMode::Standing {
            // The ratchet decides afresh at the next walk's first step.
            self.turn.reset();
        }
        // Until the policy answers this step, the last residual is held on the new feedforward.
        self.last_step = Some((tick, sample.phase, ff));
        self.solve(&ff);
        GaitState {
            header: l04_msgs::std_msgs::Header { stamp: l04_ros::stamp(stamp_s), frame_id: String::new() },
            tick,
            mode: match sample.mode {
                GaitMode::Standing => GaitState::STANDING,
                GaitMode::Stepping => GaitState::STEPPING,
                GaitMode::Stopping => GaitState::STOPPING,
            },
            phase: sample.phase,
            feedforward: ff,
            feedforward_joints: self.canonical_order.iter().map(|&k| self.ff_joints[k]).collect(),
            residual: applied,
            residual_tick: applied_tick,
        }
    }

    /// Held target = IK(feedforward + (residual + the prior's command terms)), summed in that
    /// order (the trainer's models were made so: the same bits).
    fn solve(&mut self, ff: &[f64; 6]) {
        let mut commanded = *ff;
        for ((c, r), p) in commanded.iter_mut().zip(&self.residual).zip(&self.prior_terms) {
            *c += r + p;
        }
        match self.model.inverse(&FootPlacement::from_array(commanded)) {
            Ok(ik) => {
                self.ik_clamped += u64::from(ik.clamped.any());
                self.held = ik.joints.to_array();
            }
            // Only a non-finite target fails, and residuals are checked finite: keep the last target.
            Err(e) => tracing::warn!("IK refused the target: {e}"),
        }
    }
}
