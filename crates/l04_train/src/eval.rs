//! Evaluating an exported policy in the training env (deterministic: the mean action, on
//! nominal physics or one seeded draw of train.yaml's randomisation): what the walking tests
//! check over DDS, here fast and in-process, plus the paper's smoothness figures (section 4.3).

use std::path::Path;

use l04_math::ACTION_SIZE;
use l04_policy::Mlp;

use crate::config::Randomization;
use crate::env::{L04Env, Standing, StepState, Termination, TickLog};
use crate::trainer::{TrainError, to_f32};

/// One evaluation run's figures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Evaluation {
    pub command: [f64; 3],
    /// Simulated seconds walked (less than asked if it fell).
    pub walked_s: f64,
    pub fell: bool,
    /// Mean heading-frame forward/lateral speed and yaw rate over the run.
    pub mean_velocity: [f64; 3],
    /// Base displacement in the world plane from the start (m).
    pub drift_m: f64,
    /// Mean |a_t − a_t−1| of the network's output over steps and action dimensions.
    pub mean_action_change: f64,
    /// Share of the joint targets' signal energy above [`HIGH_FREQUENCY_HZ`] (1 kHz targets,
    /// mean removed, mean over the joints that move).
    pub high_frequency_energy: f64,
    /// RMS of (joint target − measured position) over the run: the lower body's hip joints
    /// (rad) and rods (m). A PD loop made unstable by latency shows here first.
    pub tracking_rms: TrackingRms,
    /// Standard deviation of the yaw rate's 1 s means (rad/s): a heading that swings walking
    /// straight shows here, not in the mean.
    pub yaw_rate_1s_std: f64,
    /// RMS of the yaw rate about its mean over each gait cycle (rad/s): the body's yaw swing
    /// within a step. 1 s is not whole cycles (0.6 s), so ~0.17 × this leaks into
    /// `yaw_rate_1s_std`.
    pub yaw_swing_radps: f64,
    /// Mean over gait cycles and legs of a leg's highest rod-tip clearance in the cycle (m).
    pub foot_clearance_m: f64,
    /// Mechanical energy Σ|τ·q̇| per weight and distance walked (dimensionless; NaN below
    /// 0.5 m walked).
    pub cost_of_transport: f64,
}

/// The standard deviation of `values`' means over consecutive windows of `window` (none for
/// fewer than two windows).
fn window_mean_std(values: &[f64], window: usize) -> Option<f64> {
    let means: Vec<f64> = values.chunks_exact(window.max(1)).map(|c| c.iter().sum::<f64>() / c.len() as f64).collect();
    if means.len() < 2 {
        return None;
    }
    let mean = means.iter().sum::<f64>() / means.len() as f64;
    Some((means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (means.len() - 1) as f64).sqrt())
}

/// RMS of `values` about the mean of each consecutive window of `window` (NaN for none).
fn rms_about_window_means(values: &[f64], window: usize) -> f64 {
    let deviations: Vec<f64> = values
        .chunks_exact(window.max(1))
        .flat_map(|c| {
            let mean = c.iter().sum::<f64>() / c.len() as f64;
            c.iter().map(move |v| (v - mean).powi(2))
        })
        .collect();
    (deviations.iter().sum::<f64>() / deviations.len() as f64).sqrt()
}

/// Mean over consecutive windows of `window` ticks and both legs of the highest clearance.
fn apex_clearance(clearance: &[[f64; 2]], window: usize) -> f64 {
    let apexes: Vec<f64> =
        clearance.chunks_exact(window.max(1)).flat_map(|c| [0, 1].map(|k| c.iter().map(|h| h[k]).fold(f64::NEG_INFINITY, f64::max))).collect();
    apexes.iter().sum::<f64>() / apexes.len().max(1) as f64
}

/// RMS tracking error of the lower body, per joint kind.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrackingRms {
    pub hips_rad: f64,
    pub rods_m: f64,
}

impl TrackingRms {
    /// From a [`TickLog`] of `robot`'s joints.
    pub fn of(log: &TickLog, robot: &l04_params::Robot) -> Self {
        let n = robot.joints().len();
        let rms = |kind: l04_params::JointKind| {
            let joints: Vec<usize> = robot.lower_indices().iter().copied().filter(|&j| robot.joints()[j].kind == kind).collect();
            let (mut sum, mut count) = (0.0, 0usize);
            for (t, m) in log.targets.chunks_exact(n).zip(log.measured.chunks_exact(n)) {
                for &j in &joints {
                    sum += (t[j] - m[j]).powi(2);
                    count += 1;
                }
            }
            (sum / count.max(1) as f64).sqrt()
        };
        Self { hips_rad: rms(l04_params::JointKind::Revolute), rods_m: rms(l04_params::JointKind::Prismatic) }
    }
}

/// The paper's smoothness cut-off.
pub const HIGH_FREQUENCY_HZ: f64 = 10.0;

/// Share of `signal`'s energy (sampled at `rate_hz`, mean removed) above `cutoff_hz`, or
/// None for a constant signal.
pub fn energy_above(signal: &[f64], rate_hz: f64, cutoff_hz: f64) -> Option<f64> {
    use rustfft::num_complex::Complex;
    let n = signal.len();
    let mean = signal.iter().sum::<f64>() / n.max(1) as f64;
    let mut buf: Vec<Complex<f64>> = signal.iter().map(|&x| Complex::new(x - mean, 0.0)).collect();
    rustfft::FftPlanner::new().plan_fft_forward(n).process(&mut buf);
    // One-sided: bins 1..=n/2 (the negative frequencies mirror them).
    let (mut total, mut high) = (0.0, 0.0);
    for (k, c) in buf.iter().enumerate().take(n / 2 + 1).skip(1) {
        let e = c.norm_sqr();
        total += e;
        if k as f64 * rate_hz / n as f64 > cutoff_hz {
            high += e;
        }
    }
    (total > 1e-18 * n as f64).then(|| high / total)
}

/// Runs `model` for `seconds` with `command` (zero residual if `model` is None: the
/// feedforward alone).
pub fn evaluate(
    params_dir: &Path,
    mjcf: &Path,
    model: Option<&[u8]>,
    command: [f64; 3],
    seconds: f64,
    seed: u64,
    physics: Option<&Randomization>,
) -> Result<Evaluation, TrainError> {
    let figures = evaluate_schedule(params_dir, mjcf, model, &[Segment { command, seconds }], seed, physics, None)?;
    Ok(figures[0])
}

/// One command of a schedule, held for `seconds`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    pub command: [f64; 3],
    pub seconds: f64,
}

/// One policy step of an evaluation, as `l04-train --eval --trace` writes it: what a heading
/// that swings, or a gait that limps, looks like step by step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceRow {
    /// The schedule's segment (0 for a single command).
    pub segment: usize,
    /// Simulated time from the episode's start.
    pub time_s: f64,
    pub state: StepState,
    /// The network's output (zeros without a model).
    pub action: [f32; ACTION_SIZE],
}

impl TraceRow {
    pub const CSV_HEADER: &'static str = "segment,time_s,cmd_vx,cmd_vy,cmd_wz,vx,vy,wz,roll,pitch,leg_left_m,leg_right_m,a0,a1,a2,a3,a4,a5";

    pub fn csv(&self) -> String {
        let s = &self.state;
        let mut fields = vec![self.segment.to_string(), format!("{:.4}", self.time_s)];
        fields.extend(
            s.command.iter().chain(&s.velocity_xy_mps).chain([&s.yaw_rate_radps]).chain(&s.roll_pitch_rad).chain(&s.leg_length_m).map(|v| format!("{v:.5}")),
        );
        fields.extend(self.action.iter().map(|a| format!("{a:.5}")));
        fields.join(",")
    }
}

/// The network's f32 action as the env takes it.
fn widen(action: &[f32; ACTION_SIZE]) -> [f64; ACTION_SIZE] {
    action.map(f64::from)
}

/// Runs `model` through `schedule` in one episode, as a user steering the robot would: each
/// segment's command is sent when the previous one's time is up (and ramps in at
/// policy.yaml's rate). One [`Evaluation`] per segment walked; the last is where it fell, if
/// it did. Nominal physics, or one draw of `physics` (train.yaml's randomisation, scaled to
/// a level: friction, masses, COM, latency, motor strength, IMU noise and bias, maybe a
/// push) from `seed`.
pub fn evaluate_schedule(
    params_dir: &Path,
    mjcf: &Path,
    model: Option<&[u8]>,
    schedule: &[Segment],
    seed: u64,
    physics: Option<&Randomization>,
    trace: Option<&mut Vec<TraceRow>>,
) -> Result<Vec<Evaluation>, TrainError> {
    let mut env = L04Env::new(params_dir, mjcf)?;
    let mut mlp = model.map(Mlp::from_bytes).transpose()?;
    run_schedule_traced(&mut env, mlp.as_mut(), schedule, seed, physics, trace)
}

/// [`evaluate_schedule`] on an env already made (its physics and pushes as `physics` draws
/// them, else as [`L04Env::nominal`] or [`L04Env::set_pushes`] left them).
pub fn run_schedule(
    env: &mut L04Env,
    mlp: Option<&mut Mlp>,
    schedule: &[Segment],
    seed: u64,
    physics: Option<&Randomization>,
) -> Result<Vec<Evaluation>, TrainError> {
    run_schedule_traced(env, mlp, schedule, seed, physics, None)
}

/// [`run_schedule`], each policy step also appended to `trace`.
pub fn run_schedule_traced(
    env: &mut L04Env,
    mut mlp: Option<&mut Mlp>,
    schedule: &[Segment],
    seed: u64,
    physics: Option<&Randomization>,
    mut trace: Option<&mut Vec<TraceRow>>,
) -> Result<Vec<Evaluation>, TrainError> {
    if let Some(r) = physics {
        let total_s: f64 = schedule.iter().map(|s| s.seconds).sum();
        env.randomize(r, &mut l04_math::SeededRng::new(seed), total_s);
    }
    let first = schedule.first().map_or([0.0; 3], |s| s.command);
    let mut obs: Vec<f32> = to_f32(env.reset(seed, first)?);
    let mut out = [0.0f32; ACTION_SIZE];
    let mut previous: Option<[f32; ACTION_SIZE]> = None;
    let mut figures = Vec::with_capacity(schedule.len());
    for (i, segment) in schedule.iter().enumerate() {
        if i > 0 {
            env.set_command(segment.command);
        }
        env.log_ticks();
        let start = env.base_xy();
        let t0 = env.time_s();
        let (mut sum, mut n, mut changes, mut fell) = ([0.0f64; 3], 0usize, 0usize, false);
        let mut yaw_rates = Vec::new();
        let mut change = 0.0f64;
        while env.time_s() - t0 < segment.seconds {
            if let Some(m) = mlp.as_deref_mut() {
                m.run(&obs, &mut out)?;
            }
            if let Some(p) = previous {
                change += out.iter().zip(&p).map(|(a, b)| f64::from((a - b).abs())).sum::<f64>() / ACTION_SIZE as f64;
                changes += 1;
            }
            previous = Some(out);
            let (s, done) = env.step(&widen(&out))?;
            if let Some(t) = trace.as_deref_mut() {
                t.push(TraceRow { segment: i, time_s: env.time_s(), state: s, action: out });
            }
            sum[0] += s.velocity_xy_mps[0];
            sum[1] += s.velocity_xy_mps[1];
            sum[2] += s.yaw_rate_radps;
            yaw_rates.push(s.yaw_rate_radps);
            n += 1;
            match done {
                Some(Termination::Fall) => {
                    fell = true;
                    break;
                }
                Some(Termination::Stood) => break,
                _ => {}
            }
            obs = to_f32(env.observe()?);
        }
        let end = env.base_xy();
        let k = n.max(1) as f64;
        let drift_m = ((end[0] - start[0]).powi(2) + (end[1] - start[1]).powi(2)).sqrt();
        let policy_hz = f64::from(env.params().gait.params.rates.policy_hz);
        let cycle_ticks = (env.params().gait.feedforward().period_s * f64::from(env.params().gait.params.rates.hardware_hz)).round() as usize;
        let joints = env.params().robot.joints().len();
        let log = env.take_tick_log();
        let rate = f64::from(env.params().gait.params.rates.hardware_hz);
        let shares: Vec<f64> = (0..joints)
            .filter_map(|j| energy_above(&log.targets.iter().skip(j).step_by(joints).copied().collect::<Vec<_>>(), rate, HIGH_FREQUENCY_HZ))
            .collect();
        figures.push(Evaluation {
            command: segment.command,
            walked_s: env.time_s() - t0,
            fell,
            mean_velocity: [sum[0] / k, sum[1] / k, sum[2] / k],
            drift_m,
            mean_action_change: change / changes.max(1) as f64,
            high_frequency_energy: shares.iter().sum::<f64>() / shares.len().max(1) as f64,
            tracking_rms: TrackingRms::of(&log, &env.params().robot),
            yaw_rate_1s_std: window_mean_std(&yaw_rates, policy_hz.round() as usize).unwrap_or(f64::NAN),
            yaw_swing_radps: rms_about_window_means(&yaw_rates, (env.params().gait.feedforward().period_s * policy_hz).round() as usize),
            foot_clearance_m: apex_clearance(&log.clearance_m, cycle_ticks),
            cost_of_transport: if drift_m >= 0.5 { log.power_w.iter().sum::<f64>() / rate / (env.total_mass_kg() * 9.81 * drift_m) } else { f64::NAN },
        });
        if fell {
            break;
        }
    }
    Ok(figures)
}

/// What stops the walk in [`run_stop`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StopCause {
    /// `/l04/stand`: the policy steps on through the stop.
    Stand,
    /// The policy node dies: no more answers (gait's standby answers if gait_node.yaml has
    /// one, [`L04Env::step_by_standby`], else gait falls back, [`L04Env::step_unanswered`]),
    /// and pd stops after `policy_timeout_s` as the deployed one does.
    PolicyLost { policy_timeout_s: f64 },
}

/// What a stop did ([`run_stop`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StopOutcome {
    /// The gait phase when `/l04/stand` came (or the policy died).
    pub phase: f64,
    /// From the request to pd standing (s; NaN if it fell first).
    pub stopped_after_s: f64,
    /// From pd standing to the fall (s; NaN without a stand or a fall): a fall early in the
    /// stand is the stop's hand-over, late in it the stand pose itself.
    pub fell_in_stand_after_s: f64,
    pub fell: bool,
    /// Base displacement from the request to the end (m).
    pub drift_m: f64,
}

/// Stands (pd's stand, [`L04Env::tick_standing`]) until `until_s`; a push pd catches by a
/// step (pd.yaml `catch_step`) is stepped with `mlp` until gait stands again. Without a
/// policy (None: it died) pd does not catch, so a catch counts as a fall. False: a fall;
/// still stepping at `until_s` counts as up.
pub fn stand_until(env: &mut L04Env, mut mlp: Option<&mut Mlp>, until_s: f64) -> Result<bool, TrainError> {
    let mut out = [0.0f32; ACTION_SIZE];
    while env.time_s() < until_s {
        match env.tick_standing()? {
            Standing::Up => {}
            Standing::Fell => return Ok(false),
            Standing::Catching => {
                let Some(m) = mlp.as_deref_mut() else { return Ok(false) };
                let mut obs: Vec<f32> = to_f32(env.catch_step()?);
                while env.time_s() < until_s {
                    m.run(&obs, &mut out)?;
                    match env.step(&widen(&out))?.1 {
                        Some(Termination::Fall) => return Ok(false),
                        Some(Termination::Stood) => break,
                        _ => obs = to_f32(env.observe()?),
                    }
                }
            }
        }
    }
    Ok(true)
}

/// Walks `command` for `stop_at_s`, then stops (`cause`), lets the policy (if alive) step
/// through the stop and pd stand for `stand_s` more; nominal physics unless
/// [`L04Env::randomize`] or [`L04Env::set_pushes`] said otherwise.
pub fn run_stop(
    env: &mut L04Env,
    mlp: &mut Mlp,
    command: [f64; 3],
    cause: StopCause,
    stop_at_s: f64,
    stand_s: f64,
    seed: u64,
) -> Result<StopOutcome, TrainError> {
    let mut obs: Vec<f32> = to_f32(env.reset(seed, command)?);
    let mut out = [0.0f32; ACTION_SIZE];
    let mut requested: Option<(f64, f64, [f64; 2])> = None;
    let (mut policy_alive, mut stand_requested) = (true, false);
    let mut stopped_at = None;
    loop {
        if requested.is_none() && env.time_s() >= stop_at_s {
            requested = Some((env.time_s(), env.phase().unwrap_or(f64::NAN), env.base_xy()));
            policy_alive = cause == StopCause::Stand;
        }
        let stand_due = match (cause, requested) {
            (StopCause::Stand, Some(_)) => true,
            (StopCause::PolicyLost { policy_timeout_s }, Some((t, ..))) => env.time_s() - t >= policy_timeout_s,
            _ => false,
        };
        if stand_due && !stand_requested {
            env.request_stand().map_err(|e| TrainError::Config(format!("stand refused: {e}")))?;
            stand_requested = true;
        }
        let step = if policy_alive || env.has_standby() {
            mlp.run(&obs, &mut out)?;
            if policy_alive { env.step(&widen(&out))? } else { env.step_by_standby(&widen(&out))? }
        } else {
            env.step_unanswered()?
        };
        match step.1 {
            Some(Termination::Fall) => break,
            Some(Termination::Stood) => {
                stopped_at = Some(env.time_s());
                break;
            }
            _ => obs = to_f32(env.observe()?),
        }
    }
    let mut fell = stopped_at.is_none();
    let mut fell_in_stand_after_s = f64::NAN;
    if let Some(t) = stopped_at {
        fell = !stand_until(env, policy_alive.then_some(mlp), t + stand_s)?;
        if fell {
            fell_in_stand_after_s = env.time_s() - t;
        }
    }
    let (t0, phase, start) = requested.unwrap_or((f64::NAN, f64::NAN, env.base_xy()));
    let end = env.base_xy();
    Ok(StopOutcome {
        phase,
        stopped_after_s: stopped_at.map_or(f64::NAN, |t| t - t0),
        fell_in_stand_after_s,
        fell,
        drift_m: ((end[0] - start[0]).powi(2) + (end[1] - start[1]).powi(2)).sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn energy_above_a_cutoff_separates_a_slow_and_a_fast_sine() {
        let rate = 1000.0;
        let sine = |f: f64, a: f64| (0..4000).map(move |i| a * (std::f64::consts::TAU * f * i as f64 / rate).sin());
        let slow: Vec<f64> = sine(2.0, 1.0).collect();
        let fast: Vec<f64> = sine(30.0, 1.0).collect();
        assert!(energy_above(&slow, rate, 10.0).unwrap() < 1e-6);
        assert!(energy_above(&fast, rate, 10.0).unwrap() > 0.999);
        // Equal amplitudes: half the energy each; a constant has no spectrum.
        let both: Vec<f64> = sine(2.0, 1.0).zip(sine(30.0, 1.0)).map(|(a, b)| a + b + 5.0).collect();
        assert!((energy_above(&both, rate, 10.0).unwrap() - 0.5).abs() < 1e-6);
        assert_eq!(energy_above(&[0.3; 100], rate, 10.0), None);
    }

    #[test]
    fn the_in_step_swing_is_blind_to_a_turn_and_sees_the_swing_at_its_rms() {
        // 24 ticks per cycle (0.6 s at 40 Hz): a steady 0.3 rad/s turn plus a 0.2 rad/s sine
        // over the cycle. The 1 s windows (40 ticks) cut the sine mid-cycle and see part of it.
        let cycle = 24;
        let swing: Vec<f64> = (0..cycle * 20).map(|i| 0.3 + 0.2 * (std::f64::consts::TAU * i as f64 / cycle as f64).sin()).collect();
        let rms = rms_about_window_means(&swing, cycle);
        assert!((rms - 0.2 / 2f64.sqrt()).abs() < 1e-9, "{rms}");
        assert!(rms_about_window_means(&[0.3; 240], cycle) < 1e-12);
        assert!(window_mean_std(&swing, 40).unwrap() > 0.01);
        assert!(window_mean_std(&swing, cycle).unwrap() < 1e-9);
        assert!(rms_about_window_means(&[], cycle).is_nan());
    }
}
