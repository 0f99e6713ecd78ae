//! One training environment on the deployment code (see the crate docs).

use std::path::Path;

use l04_bridge::{Bridge, BridgeParams};
use l04_fake_hw::{FakeHardware, FakeHwParams, Pacing};
use l04_gait::{GaitNode, GaitNodeParams};
use l04_math::{ACTION_SIZE, roll_pitch};
use l04_msgs::l04_msgs::{GaitState, JointEfforts, JointTargets, MotorCommand, MotorState};
use l04_msgs::sensor_msgs::{Imu, JointState};
use l04_params::{NodeParamsSource, Params, Policy};
use l04_pd::runtime::mode_message;
use l04_pd::{Mode, PdNode, PdParams, StampedImu, StampedTargets, StartupMode, StateIn};
use l04_policy_node::{Observer, StampedImu as PolicyImu};
use l04_sim::L04Sim;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum EnvError {
    #[error(transparent)]
    Params(#[from] l04_params::ParamsError),
    #[error(transparent)]
    Sim(#[from] l04_sim::SimError),
    #[error(transparent)]
    Hardware(#[from] l04_fake_hw::FakeHwError),
    #[error("pd: {0}")]
    Pd(#[from] l04_pd::PdParamError),
    #[error("the walk did not start within {0} ticks")]
    NoWalk(u64),
    #[error("observation: {0}")]
    Observation(#[from] l04_policy_node::Skip),
}

/// A world-frame velocity's x/y in the heading frame of `orientation` (yaw only: x forward
/// along the heading, y left), what the velocity command means.
fn heading_frame_xy(orientation: &UnitQuaternion<f64>, v_world: [f64; 3]) -> [f64; 2] {
    let (s, c) = orientation.euler_angles().2.sin_cos();
    [c * v_world[0] + s * v_world[1], -s * v_world[0] + c * v_world[1]]
}

/// What a standing tick ended in ([`L04Env::tick_standing`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Standing {
    Up,
    Fell,
    /// pd steps to catch a push (pd.yaml `catch_step`).
    Catching,
}

/// Width of [`L04Env::privileged`].
pub const PRIVILEGED_SIZE: usize = 9;

/// Who answered a policy step ([`L04Env::step_as`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Answer {
    Policy,
    Standby,
}

/// Why an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Termination {
    /// pd left walk (its tilt watchdog: a fall) or the base dropped below the limit.
    Fall,
    /// The episode's time is up (not a failure: the value bootstraps).
    TimeLimit,
    /// A stop ([`L04Env::request_stand`]) ended: pd stands, gait and the policy are out.
    Stood,
}

/// The state after one policy step, for the rewards.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepState {
    /// Base linear velocity in the heading frame (x forward, y left), m/s.
    pub velocity_xy_mps: [f64; 2],
    pub yaw_rate_radps: f64,
    pub roll_pitch_rad: [f64; 2],
    pub base_height_m: f64,
    /// Commanded virtual-leg lengths (left, right: feedforward + the policy's residual, the
    /// paper's periodic reward) and the feedforward's alone at this step.
    pub leg_length_m: [f64; 2],
    pub leg_length_ff_m: [f64; 2],
    /// The smoothed command the robot is asked (vx, vy, wz): the reward's target and what the
    /// observation holds.
    pub command: [f64; 3],
}

/// Every tick's joint targets (pd's input) and the measured joint positions pd saw with them
/// (canonical order, one row of `joint count` values per tick each), the rod tips' height
/// above the floor (left, right) and the mechanical power the drivers put in, Σ|τ·q̇| (W).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TickLog {
    pub targets: Vec<f64>,
    pub measured: Vec<f64>,
    pub clearance_m: Vec<[f64; 2]>,
    pub power_w: Vec<f64>,
}

pub struct L04Env {
    params: Params,
    policy: Policy,
    hw_cfg: FakeHwParams,
    /// fake_hw.yaml as loaded: the nominal driver model ([`nominal`](Self::nominal)).
    hw_nominal: FakeHwParams,
    /// The physics of the next reset (see [`L04Env::randomize`]).
    physics: l04_sim::PhysicsVariation,
    bridge_cfg: BridgeParams,
    gait_cfg: GaitNodeParams,
    pd_cfg: PdParams,
    /// pd.yaml's stand ramp (training starts walking without one).
    pd_file_ramp_s: f64,
    /// None only while a reset swaps it.
    hw: Option<FakeHardware>,
    bridge: Bridge,
    gait: GaitNode,
    pd: PdNode,
    observer: Observer,
    hz: u32,
    // The messages of one tick, as they pass between the nodes on the robot.
    motor_state: MotorState,
    hw_imu: Imu,
    joint_state: JointState,
    imu: Imu,
    efforts: JointEfforts,
    /// pd's PD law for the tick (the drivers' command when they take efforts).
    pd_efforts: Vec<f64>,
    command: MotorCommand,
    targets: JointTargets,
    last_target: Option<StampedTargets>,
    pd_imu: Option<StampedImu>,
    gait_state: Option<GaitState>,
    /// Minimum base height before the episode counts as a fall (m).
    pub min_base_height_m: f64,
    /// The reset rule for the first swing; None: gait.yaml's, as deployed (training draws it:
    /// [`set_first_swing`](Self::set_first_swing)).
    first_swing: Option<l04_math::FirstSwing>,
    /// Every tick's joint targets (pd's input) and measured positions while logging (evaluation).
    tick_log: Option<TickLog>,
}

impl L04Env {
    /// The env for the params in `params_dir` (robot, gait, the nodes' own files, policy.yaml)
    /// and the MJCF `model`. pd starts walking at once (stand ramp of one tick); gait and
    /// pd keep every other setting of their files.
    pub fn new(params_dir: &Path, model: &Path) -> Result<Self, EnvError> {
        let params = Params::load(params_dir)?;
        let policy = l04_params::load_policy(params_dir, &params.robot)?;
        let source = |file: &str| NodeParamsSource { files: vec![params_dir.join(file)], overrides: vec![] };
        let mut hw_cfg: FakeHwParams = l04_params::read_checked_node_params("/", "fake_hw", &source("fake_hw.yaml"), &params)?;
        hw_cfg.pacing = Pacing::Lockstep;
        hw_cfg.model_file = model.to_path_buf();
        let bridge_cfg: BridgeParams = l04_params::read_checked_node_params("/", "bridge", &source("bridge.yaml"), &params)?;
        let mut gait_cfg: GaitNodeParams = l04_params::read_checked_node_params("/", "gait", &source("gait_node.yaml"), &params)?;
        gait_cfg.expect_policy = true;
        let mut pd_cfg: PdParams = l04_params::read_checked_node_params("/", "pd", &source("pd.yaml"), &params)?;
        let pd_file_ramp_s = pd_cfg.stand_ramp_s;
        pd_cfg.startup_mode = StartupMode::Walk;
        pd_cfg.startup_delay_s = 0.0;
        pd_cfg.stand_ramp_s = 0.0;
        pd_cfg.policy_timeout_s = 0.0;
        let sim = L04Sim::load(model, &params.robot)?;
        let hw = FakeHardware::new(sim, &params, &hw_cfg)?;
        let n = params.robot.joints().len();
        Ok(Self {
            hw: Some(hw),
            bridge: Bridge::new(&params, bridge_cfg.clone()),
            gait: GaitNode::new(&params, &gait_cfg),
            pd: PdNode::new(&params, pd_cfg.clone())?,
            observer: Observer::new(&params, policy.clone()),
            hz: params.gait.params.rates.hardware_hz,
            motor_state: MotorState::default(),
            hw_imu: Imu {
                header: l04_msgs::std_msgs::Header { frame_id: params.hardware.params.imu.frame_id.clone(), ..Default::default() },
                ..Imu::default()
            },
            joint_state: JointState::default(),
            imu: Imu::default(),
            efforts: JointEfforts::default(),
            pd_efforts: vec![0.0; n],
            command: MotorCommand::default(),
            targets: JointTargets::default(),
            last_target: None,
            pd_imu: None,
            gait_state: None,
            min_base_height_m: 0.55,
            first_swing: None,
            tick_log: None,
            params,
            policy,
            hw_nominal: hw_cfg.clone(),
            hw_cfg,
            physics: l04_sim::PhysicsVariation::default(),
            bridge_cfg,
            gait_cfg,
            pd_cfg,
            pd_file_ramp_s,
        })
    }

    fn hw(&self) -> &FakeHardware {
        self.hw.as_ref().expect("present outside reset")
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    pub fn observation_size(&self) -> usize {
        self.policy.observation.size()
    }

    /// Starts an episode from the stand keyframe with `seed` (gait's first swing draw);
    /// runs until the first policy step of the walk and returns its observation.
    pub fn reset(&mut self, seed: u64, command: [f64; 3]) -> Result<&[f64], EnvError> {
        self.restart(seed, command, &self.pd_cfg.clone())?;
        self.observer.set_command(command, 0.0);
        self.observer.reset();
        self.run_to_walk()
    }

    /// Ticks until gait's first step of a walk pd has entered; its observation.
    fn run_to_walk(&mut self) -> Result<&[f64], EnvError> {
        const MAX_WARMUP: u64 = 500;
        let until = self.hw().tick() + MAX_WARMUP;
        while self.hw().tick() < until {
            if let Some(gs) = self.tick_once()?
                && self.gait.walking()
            {
                self.gait_state = Some(gs);
                return self.observe();
            }
        }
        Err(EnvError::NoWalk(MAX_WARMUP))
    }

    /// pd caught a push standing ([`Standing::Catching`]): runs to gait's first step and
    /// returns its observation (a fresh history, as the policy node starts one). Step the
    /// policy until [`Termination::Stood`], then stand on.
    pub fn catch_step(&mut self) -> Result<&[f64], EnvError> {
        // The stand after the catch ramps as deployed (episodes start on the keyframe, no
        // ramp): without it pd stood on the stopped stance and caught again the same tick.
        self.pd.set_tunable("stand_ramp_s", self.pd_file_ramp_s).expect("pd.yaml's own value");
        self.observer.reset();
        self.run_to_walk()
    }

    /// Seconds left of pd's stand ramp (0 when done or not standing).
    pub fn stand_ramp_remaining_s(&self) -> f64 {
        self.pd.ramp_remaining_s()
    }

    /// Pushes pd caught by a step since the reset (pd.yaml `catch_step`).
    pub fn catches(&self) -> u64 {
        self.pd.counters.catches
    }

    /// fake_hw's start (its own reset of the simulator with the drawn physics), then fresh
    /// nodes, pd configured by `pd_cfg`.
    fn restart(&mut self, seed: u64, command: [f64; 3], pd_cfg: &PdParams) -> Result<(), EnvError> {
        let mut sim = self.hw.take().expect("present outside reset").into_sim();
        sim.set_physics(&self.physics)?;
        self.hw = Some(FakeHardware::new(sim, &self.params, &self.hw_cfg)?);
        self.bridge = Bridge::new(&self.params, self.bridge_cfg.clone());
        let gait = GaitNode::new(&self.params, &GaitNodeParams { seed, ..self.gait_cfg.clone() });
        self.gait = match self.first_swing {
            Some(rule) => gait.with_first_swing(rule),
            None => gait,
        };
        self.gait.set_command(command);
        self.pd = PdNode::new(&self.params, pd_cfg.clone())?;
        self.observer = Observer::new(&self.params, self.policy.clone());
        self.last_target = None;
        self.pd_imu = None;
        self.gait_state = None;
        Ok(())
    }

    /// Starts an episode standing: pd holds the default pose (stand mode, no ramp: the stand
    /// keyframe), gait and the policy stay out. Step it with [`tick_standing`](Self::tick_standing).
    pub fn reset_standing(&mut self, seed: u64) -> Result<(), EnvError> {
        let pd_cfg = PdParams { startup_mode: StartupMode::Stand, ..self.pd_cfg.clone() };
        self.restart(seed, [0.0; 3], &pd_cfg)
    }

    /// One 1 kHz tick standing: still up, fallen (pd left stand for a fault, or the base sank
    /// below the fall height), or pd stepping to catch a push ([`catch_step`](Self::catch_step)).
    pub fn tick_standing(&mut self) -> Result<Standing, EnvError> {
        self.tick_once()?;
        if self.hw().sim().base_position()[2] < self.min_base_height_m {
            return Ok(Standing::Fell);
        }
        Ok(match self.pd.mode() {
            Mode::Stand => Standing::Up,
            Mode::Catch => Standing::Catching,
            _ => Standing::Fell,
        })
    }

    /// `/l04/stand` while walking, as an operator stops the robot: pd stops (the command
    /// winds down, gait stands at double support), then stands with pd.yaml's stand ramp.
    /// Keep stepping the policy until [`Termination::Stood`], then [`tick_standing`](Self::tick_standing).
    pub fn request_stand(&mut self) -> Result<Mode, l04_pd::Refused> {
        self.pd.set_tunable("stand_ramp_s", self.pd_file_ramp_s).expect("pd.yaml's own value");
        self.pd.request(l04_pd::Request::Stand, "operator")
    }

    /// The pushes of the next episodes (fake_hw's driver model: world-frame forces on the
    /// base), instead of [`randomize`](Self::randomize)'s draw.
    pub fn set_pushes(&mut self, pushes: Vec<l04_fake_hw::Push>) {
        self.hw_cfg.pushes = pushes;
    }

    /// Draws this episode's physics (friction, link masses, base COM) and hardware (latency,
    /// motor strength, IMU noise and bias, initial pose noise, a push) for the next
    /// [`reset`](Self::reset); `episode_s` bounds the push time.
    pub fn randomize(&mut self, r: &crate::config::Randomization, rng: &mut l04_math::SeededRng, episode_s: f64) {
        use l04_math::Interval;
        let range = |r: [f64; 2]| Interval::new(r[0], r[1]);
        self.physics = l04_sim::PhysicsVariation {
            friction_scale: rng.in_interval(range(r.friction)),
            mass_scale: (0..self.hw().sim().body_count()).map(|_| rng.in_interval(range(r.link_mass))).collect(),
            base_com_offset_m: std::array::from_fn(|_| rng.symmetric(r.base_com_offset_m)),
        };
        let c = &mut self.hw_cfg;
        let [lo, hi] = r.actuation_latency_ticks;
        c.actuation_latency_ticks = lo + ((rng.uniform() * f64::from(hi.saturating_sub(lo) + 1)) as u32).min(hi.saturating_sub(lo));
        c.motor_strength = rng.in_interval(range(r.motor_strength));
        c.imu_gyro_noise_radps = rng.uniform() * r.imu_gyro_noise_radps;
        c.imu_gyro_bias_radps = std::array::from_fn(|_| rng.symmetric(r.imu_gyro_bias_radps));
        c.initial_joint_noise = r.initial_joint_noise;
        c.seed = (rng.uniform() * 1e9) as u64;
        c.pushes.clear();
        for _ in 0..r.pushes_per_episode {
            if rng.uniform() < r.push_probability {
                let angle = rng.uniform() * std::f64::consts::TAU;
                c.pushes.push(l04_fake_hw::Push {
                    time_s: 1.0 + rng.uniform() * (episode_s - 2.0).max(0.0),
                    duration_s: r.push_duration_s,
                    force_n: [r.push_force_n * angle.cos(), r.push_force_n * angle.sin(), 0.0],
                });
            }
        }
    }

    /// The next episodes on nominal physics and fake_hw.yaml's driver model (undoing
    /// [`randomize`](Self::randomize) and [`set_pushes`](Self::set_pushes)).
    pub fn nominal(&mut self) {
        self.physics = l04_sim::PhysicsVariation::default();
        self.hw_cfg = self.hw_nominal.clone();
    }

    /// A new command target (the observation's command ramps to it at policy.yaml's rate;
    /// gait's reset rule sees it at once, as gait_node sees /cmd_vel).
    pub fn set_command(&mut self, command: [f64; 3]) {
        let now = self.hw().time_s();
        self.observer.set_command(command, now);
        self.gait.set_command(command);
    }

    /// The reset rule of the next episodes instead of gait.yaml's (None: gait.yaml's). The
    /// trainer draws the first swing at random, as the paper trains: the policy learns both
    /// starts whichever rule the robot runs.
    pub fn set_first_swing(&mut self, rule: Option<l04_math::FirstSwing>) {
        self.first_swing = rule;
    }

    /// One policy step: the network's raw output `raw` for the last observation is mapped
    /// (clip(scale · raw)), applied from the next tick, and the 1 kHz chain runs to the next
    /// policy step. Returns the next observation and the state for the rewards, or why the
    /// episode ended.
    pub fn step(&mut self, raw: &[f64; ACTION_SIZE]) -> Result<(StepState, Option<Termination>), EnvError> {
        self.step_as(raw, Answer::Policy)
    }

    /// A policy step the policy node does not answer, answered by gait's standby copy of the
    /// policy (gait_node.yaml `standby`): `raw` is the same network's output for the same
    /// observation (the standby builds the policy node's), applied as the deployed gait
    /// applies the standby's ([`GaitNode::apply_standby`]).
    pub fn step_by_standby(&mut self, raw: &[f64; ACTION_SIZE]) -> Result<(StepState, Option<Termination>), EnvError> {
        self.step_as(raw, Answer::Standby)
    }

    /// Whether the deployed gait runs a standby policy (gait_node.yaml `standby`).
    pub fn has_standby(&self) -> bool {
        self.gait_cfg.standby
    }

    fn step_as(&mut self, raw: &[f64; ACTION_SIZE], by: Answer) -> Result<(StepState, Option<Termination>), EnvError> {
        let gait_tick = self.gait_state.as_ref().map_or(0, |g| g.tick);
        match self.observer.act(raw) {
            Ok(action) => {
                let command = self.observer.command();
                match by {
                    Answer::Policy => self.gait.apply_action(gait_tick, action, command),
                    Answer::Standby => self.gait.apply_standby(gait_tick, action, command),
                };
            }
            // A non-finite output: feedforward only, as the deployed gait does; the episode ends.
            Err(_) => return Ok((self.step_state(), Some(Termination::Fall))),
        }
        self.run_to_next_step()
    }

    /// A policy step the policy does not answer (its node died): gait falls back as the
    /// deployed one does ([`GaitNode::fall_back`]), and the chain runs to the next step.
    pub fn step_unanswered(&mut self) -> Result<(StepState, Option<Termination>), EnvError> {
        self.gait.fall_back();
        self.run_to_next_step()
    }

    fn run_to_next_step(&mut self) -> Result<(StepState, Option<Termination>), EnvError> {
        loop {
            let gs = self.tick_once()?;
            if self.pd.mode() == Mode::Stand && self.hw().sim().base_position()[2] >= self.min_base_height_m {
                return Ok((self.step_state(), Some(Termination::Stood)));
            }
            if !self.pd.mode().follows_gait() || self.hw().sim().base_position()[2] < self.min_base_height_m {
                return Ok((self.step_state(), Some(Termination::Fall)));
            }
            if let Some(gs) = gs {
                self.gait_state = Some(gs);
                return Ok((self.step_state(), None));
            }
        }
    }

    /// The observation of the current policy step (after [`reset`](Self::reset) or [`step`](Self::step)).
    pub fn observe(&mut self) -> Result<&[f64], EnvError> {
        let gs = self.gait_state.as_ref().expect("reset first");
        // As the policy node gets them: joint_states and imu/data of this tick, from the bridge.
        let js = &self.joint_state;
        let imu = l04_ros::convert::imu_sample(&self.imu).map(|sample| PolicyImu { stamp_s: self.imu.header.stamp.as_secs_f64(), sample });
        Ok(self.observer.observe(gs, Some((js.header.stamp.as_secs_f64(), &js.position, &js.velocity)), imu.as_ref())?)
    }

    /// The simulator's state hash (bit-identical states, equal hashes; fake_hw reports the same).
    pub fn state_hash(&self) -> u64 {
        self.hw().sim().state_hash()
    }

    /// Base position in the world plane (m).
    pub fn base_xy(&self) -> [f64; 2] {
        let p = self.hw().sim().base_position();
        [p[0], p[1]]
    }

    /// Starts (or restarts) logging every tick's joint targets and measured positions.
    pub fn log_ticks(&mut self) {
        self.tick_log = Some(TickLog::default());
    }

    /// What was logged since [`log_ticks`](Self::log_ticks); logging stops.
    pub fn take_tick_log(&mut self) -> TickLog {
        self.tick_log.take().unwrap_or_default()
    }

    /// Simulator steps since the reset.
    pub fn tick(&self) -> u64 {
        self.hw().tick()
    }

    /// The gait phase of the last policy step (None before the walk).
    pub fn phase(&self) -> Option<f64> {
        self.gait_state.as_ref().map(|g| g.phase)
    }

    /// The robot's mass in this episode's physics (kg).
    pub fn total_mass_kg(&self) -> f64 {
        self.hw().sim().total_mass_kg()
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.hw().time_s()
    }

    /// One 1 kHz tick as fake_hw and the composed chain run it in lockstep, with the same
    /// messages and conversions; gait's state on policy steps.
    fn tick_once(&mut self) -> Result<Option<GaitState>, EnvError> {
        let hw = self.hw.as_mut().expect("present outside reset");
        hw.motor_state(&mut self.motor_state);
        let raw = hw.imu();
        self.hw_imu.header.stamp = self.motor_state.header.stamp;
        l04_ros::convert::fill_imu(&mut self.hw_imu, &raw);
        // bridge: IMU first, then the state (the driver's order); refusals leave the last value.
        if self.bridge.on_imu(&self.hw_imu, &mut self.imu).is_ok()
            && let Some(sample) = l04_ros::convert::imu_sample(&self.imu)
        {
            self.pd_imu = Some(StampedImu { stamp_s: self.imu.header.stamp.as_secs_f64(), sample });
        }
        let state_ok = self.bridge.on_motor_state(&self.motor_state, &mut self.joint_state).is_ok();
        let stamp = self.joint_state.header.stamp;
        let slot = l04_ros::tick_slot(&stamp, self.hz);
        let stamp_s = stamp.as_secs_f64();
        let mut gs = None;
        if state_ok {
            self.pd.on_gait_state(self.gait.standing());
            let state = StateIn { slot, stamp_s, position: &self.joint_state.position, velocity: &self.joint_state.velocity };
            self.pd.on_state(&state, self.pd_imu.as_ref(), self.last_target.as_ref(), &mut self.pd_efforts);
            self.pd.fill_command(&self.pd_efforts, &mut self.efforts);
            self.efforts.header.stamp = stamp;
            self.efforts.tick = slot;
            self.efforts.mode = self.pd.mode().code();
            if self.bridge.on_efforts(&self.efforts, &mut self.command).is_ok() {
                hw.offer(&self.command, Pacing::Lockstep);
            }
            for t in self.pd.take_transitions() {
                self.gait.on_mode(&mode_message(&t));
                self.observer.on_mode(t.mode.code());
            }
            gs = self.gait.on_tick(slot, stamp_s, &mut self.targets);
            let entry = self.last_target.get_or_insert_with(|| StampedTargets { slot: 0, stamp_s: 0.0, position: Vec::new() });
            entry.slot = self.targets.tick;
            entry.stamp_s = self.targets.header.stamp.as_secs_f64();
            entry.position.clear();
            entry.position.extend_from_slice(&self.targets.position);
            if let Some(log) = self.tick_log.as_mut() {
                log.targets.extend_from_slice(&self.targets.position);
                log.measured.extend_from_slice(&self.joint_state.position);
                let sim = hw.sim();
                log.clearance_m.push([sim.rod_tip_clearance_m(l04_math::Side::Left), sim.rod_tip_clearance_m(l04_math::Side::Right)]);
                // What the drivers applied (the state reports it): with driver PD and a delay it
                // is not pd's own estimate.
                log.power_w.push(self.joint_state.effort.iter().zip(&self.joint_state.velocity).map(|(t, v)| (t * v).abs()).sum());
            }
        }
        hw.step()?;
        Ok(gs)
    }

    /// The critic's privileged inputs (training only; the deployed actor never sees them):
    /// the simulator's base linear velocity in the heading frame (3, m/s) and height (m),
    /// this episode's friction and motor-strength scales, its actuation latency (s), and the
    /// push acting now (world x, y, in 100 N).
    pub fn privileged(&self) -> [f64; PRIVILEGED_SIZE] {
        let sim = self.hw().sim();
        let (v, _) = sim.base_velocity();
        let [vx, vy] = heading_frame_xy(&self.base_orientation(), v);
        let t = self.time_s();
        let push = self.hw_cfg.pushes.iter().find(|p| (p.time_s..p.time_s + p.duration_s).contains(&t)).map_or([0.0; 3], |p| p.force_n);
        [
            vx,
            vy,
            v[2],
            sim.base_position()[2],
            self.physics.friction_scale,
            self.hw_cfg.motor_strength,
            f64::from(self.hw_cfg.actuation_latency_ticks) / f64::from(self.hz),
            push[0] / 100.0,
            push[1] / 100.0,
        ]
    }

    /// The simulator's base orientation in the world.
    fn base_orientation(&self) -> UnitQuaternion<f64> {
        let q = self.hw().sim().base_quat_wxyz();
        UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]))
    }

    fn step_state(&self) -> StepState {
        let sim = self.hw().sim();
        let (v_world, w_body) = sim.base_velocity();
        let orientation = self.base_orientation();
        let (roll, pitch) = roll_pitch(&orientation);
        let model = self.params.robot.leg_model();
        let commanded = model.forward(&self.gait.commanded());
        // The periodic reward's pattern: the feedforward's placement at this step's phase,
        // through the IK — also when the prior is not applied (the no-prior baseline).
        let ff = self.gait_state.as_ref().and_then(|g| {
            let placement = self.params.gait.feedforward().placement_at(g.phase);
            model.inverse(&placement).ok().map(|ik| model.forward(&ik.joints))
        });
        let lengths = |p: &l04_math::PerSide<l04_math::LegPose>| [p[l04_math::Side::Left].leg_length_m, p[l04_math::Side::Right].leg_length_m];
        StepState {
            velocity_xy_mps: heading_frame_xy(&orientation, v_world),
            yaw_rate_radps: l04_math::world_yaw_rate_radps(&orientation, &Vector3::from(w_body)),
            roll_pitch_rad: [roll, pitch],
            base_height_m: sim.base_position()[2],
            leg_length_m: lengths(&commanded),
            leg_length_ff_m: ff.as_ref().map_or([0.0; 2], lengths),
            command: self.observer.command(),
        }
    }
}
