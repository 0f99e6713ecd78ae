//! The policy's benchmark (`l04-train --benchmark MODEL`): the walking targets of the policy
//! issue as one run of the training env, each case a verdict, printed as a table and written
//! as CSV. Cases:
//! - **nominal**: each command of [`COMMANDS`] for [`MEASURE_S`] after a [`SETTLE_S`] settle,
//!   judged by [`Bands`] (tracking, unasked axes, heading steadiness, zero-command drift, no
//!   fall), with the gait-quality figures beside it;
//! - **randomised**: each command on `draws` seeded draws of train.yaml's full randomisation
//!   (friction, masses, COM, actuation delay, motor strength, gyro noise and bias, a push in
//!   half of them): the share that walks the whole time;
//! - **pushed**: [`PUSH_N`] for 0.1 s from four directions at eight instants over a gait
//!   cycle, standing still (pd's stand mode), stepping in place and walking at 0.3 m/s;
//! - **noisy**: each command with twice train.yaml's observation noise (gyro noise and bias)
//!   on nominal physics, `draws / 4` seeds;
//! - **sim2sim**: the nominal cases again on other MJCF models (another integrator, solver
//!   or contact setting the policy was not trained on), when given;
//! - **stops**: `/l04/stand` stepping in place and walking at 0.3 m/s, at sixteen instants
//!   over a gait cycle (pd stops the gait, then stands): no fall; and on `draws / 2`
//!   randomised draws each (train.yaml's ranges without pushes), one instant per draw;
//! - **policy lost**: the same instants and draws, the policy node dying instead (gait's
//!   standby answers if gait_node.yaml has one, else gait falls back; pd stops after the
//!   launch scripts' `policy_timeout_s`): no fall.
//!
//! Long (minutes on two cores): a measurement for docs, not a CI test.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use l04_policy::Mlp;

use crate::config::Randomization;
use crate::env::L04Env;
use crate::eval::{Evaluation, Segment, StopCause, run_schedule, stand_until};
use crate::trainer::TrainError;

/// The nominal grid: forward and backward, sideways, turning in place, walking turns, zero.
pub const COMMANDS: [[f64; 3]; 14] = [
    [-0.3, 0.0, 0.0],
    [-0.15, 0.0, 0.0],
    [0.15, 0.0, 0.0],
    [0.3, 0.0, 0.0],
    [0.5, 0.0, 0.0],
    [0.0, -0.2, 0.0],
    [0.0, 0.2, 0.0],
    [0.0, 0.0, -0.6],
    [0.0, 0.0, -0.3],
    [0.0, 0.0, 0.3],
    [0.0, 0.0, 0.6],
    [0.3, 0.0, 0.3],
    [0.3, 0.0, -0.3],
    [0.0, 0.0, 0.0],
];

pub const SETTLE_S: f64 = 3.0;
pub const MEASURE_S: f64 = 20.0;
/// The push of the pushed cases (N, for 0.1 s).
pub const PUSH_N: f64 = 60.0;
const PUSH_S: f64 = 0.1;
/// Stop requests per mode, spread over one gait cycle.
const STOP_INSTANTS: usize = 16;

/// Command changes a user steers through (nominal physics): each `from` held
/// `STEER_LEAD_S` plus one of `STEER_INSTANTS` instants spread over a second (every
/// phase of a gait cycle up to 1 s), then `to` for `STEER_HOLD_S`. A policy that holds
/// every command of the grid may still fall between two.
pub const STEERING: [([f64; 3], [f64; 3]); 6] = [
    ([0.3, 0.0, 0.0], [0.0, 0.0, 0.4]),
    ([0.3, 0.0, 0.0], [0.0, 0.0, -0.4]),
    ([0.0, 0.0, 0.4], [0.3, 0.0, 0.0]),
    ([0.5, 0.0, 0.0], [0.0, 0.0, 0.0]),
    ([0.0, 0.0, 0.0], [0.5, 0.0, 0.0]),
    ([0.3, 0.0, 0.0], [-0.3, 0.0, 0.0]),
];
const STEER_INSTANTS: usize = 8;
const STEER_LEAD_S: f64 = 8.0;
const STEER_HOLD_S: f64 = 10.0;

/// The nominal targets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bands {
    /// An asked axis within this share of the command...
    pub relative: f64,
    /// ...or within these (vx, vy m/s; wz rad/s), whichever is larger.
    pub absolute: [f64; 3],
    /// Unasked lateral speed and yaw rate below these.
    pub unasked_vy_mps: f64,
    pub unasked_wz_radps: f64,
    /// Walking straight: the yaw rate's 1 s means vary less than this (std, rad/s).
    pub heading_std_radps: f64,
    /// Zero command: displacement over the measurement below this (m).
    pub zero_drift_m: f64,
}

impl Default for Bands {
    fn default() -> Self {
        Self { relative: 0.15, absolute: [0.03, 0.03, 0.05], unasked_vy_mps: 0.05, unasked_wz_radps: 0.05, heading_std_radps: 0.05, zero_drift_m: 0.15 }
    }
}

impl Bands {
    /// What `e` misses of the bands for its command (empty: every target met).
    pub fn misses(&self, e: &Evaluation) -> Vec<String> {
        let c = e.command;
        let v = e.mean_velocity;
        let mut out = Vec::new();
        if e.fell {
            out.push(format!("fell after {:.1} s", e.walked_s));
        }
        const AXES: [&str; 3] = ["vx", "vy", "wz"];
        for k in 0..3 {
            if c[k] != 0.0 {
                let tolerance = (self.relative * c[k].abs()).max(self.absolute[k]);
                if (v[k] - c[k]).abs() > tolerance {
                    out.push(format!("{} {:+.3} for {:+.2} (band ±{tolerance:.3})", AXES[k], v[k], c[k]));
                }
            }
        }
        if c[1] == 0.0 && v[1].abs() >= self.unasked_vy_mps {
            out.push(format!("unasked vy {:+.3}", v[1]));
        }
        if c[2] == 0.0 && v[2].abs() >= self.unasked_wz_radps {
            out.push(format!("unasked wz {:+.3}", v[2]));
        }
        if c[0] != 0.0 && c[1] == 0.0 && c[2] == 0.0 && !(e.yaw_rate_1s_std < self.heading_std_radps) {
            out.push(format!("heading swings: 1 s yaw-rate std {:.3}", e.yaw_rate_1s_std));
        }
        if c == [0.0; 3] && e.drift_m >= self.zero_drift_m {
            out.push(format!("drift {:.2} m", e.drift_m));
        }
        out
    }
}

/// How the robot is when pushed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PushMode {
    /// pd's stand mode, no gait, no policy.
    Standing,
    SteppingInPlace,
    Walking,
}

impl PushMode {
    pub const ALL: [PushMode; 3] = [PushMode::Standing, PushMode::SteppingInPlace, PushMode::Walking];

    fn name(self) -> &'static str {
        match self {
            PushMode::Standing => "standing",
            PushMode::SteppingInPlace => "stepping in place",
            PushMode::Walking => "walking 0.3 m/s",
        }
    }

    fn command(self) -> [f64; 3] {
        match self {
            PushMode::Walking => [0.3, 0.0, 0.0],
            _ => [0.0; 3],
        }
    }
}

/// One case of the benchmark.
#[derive(Clone, Debug, PartialEq)]
enum Case {
    Nominal {
        command: [f64; 3],
        model: usize,
    },
    Randomised {
        command: [f64; 3],
        seed: u64,
    },
    Pushed {
        mode: PushMode,
        direction_deg: f64,
        instant: usize,
    },
    Noisy {
        command: [f64; 3],
        seed: u64,
    },
    /// `seed`: randomised physics (no pushes); None: nominal. `lost`: the policy dies instead
    /// of `/l04/stand` coming.
    Stop {
        mode: PushMode,
        instant: usize,
        seed: Option<u64>,
        lost: bool,
    },
    /// pd's stand alone (no gait, no policy) on randomised physics without pushes.
    Stand {
        seed: u64,
    },
    /// One command change of [`STEERING`] at one instant.
    Steer {
        from: [f64; 3],
        to: [f64; 3],
        instant: usize,
    },
}

impl Case {
    /// The group its outcome is reported in (what `--only` selects).
    fn group(&self) -> &'static str {
        match self {
            Case::Nominal { model: 0, .. } => "nominal",
            Case::Nominal { .. } => "sim2sim",
            Case::Randomised { .. } => "randomised",
            Case::Pushed { .. } => "pushed",
            Case::Noisy { .. } => "noisy",
            Case::Stop { seed: None, lost: false, .. } => "stops",
            Case::Stop { seed: Some(_), lost: false, .. } => "stops randomised",
            Case::Stop { seed: None, lost: true, .. } => "policy lost",
            Case::Stop { seed: Some(_), lost: true, .. } => "policy lost randomised",
            Case::Stand { .. } => "stand randomised",
            Case::Steer { .. } => "steering",
        }
    }
}

/// Every group a benchmark reports.
pub const GROUPS: [&str; 11] = [
    "nominal",
    "sim2sim",
    "randomised",
    "pushed",
    "noisy",
    "stops",
    "stops randomised",
    "policy lost",
    "policy lost randomised",
    "stand randomised",
    "steering",
];

/// pd's `policy_timeout_s` in the policy-lost cases: the launch scripts' (sim.sh, the robot's units).
const POLICY_TIMEOUT_S: f64 = 0.2;

/// How long a randomised stand is held (s).
const STAND_S: f64 = 10.0;

/// One case's outcome.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// nominal, randomised, pushed, noisy, `sim2sim:<model>`
    pub group: String,
    /// The command, or what was pushed.
    pub what: String,
    pub seed: u64,
    /// The measurement's figures (None standing: no gait).
    pub figures: Option<Evaluation>,
    pub survived: bool,
    /// The targets missed (nominal and sim2sim), empty when met.
    pub misses: Vec<String>,
}

/// What to run.
#[derive(Clone, Debug)]
pub struct Plan {
    pub params_dir: PathBuf,
    /// The training model first, then the sim2sim variants.
    pub models: Vec<PathBuf>,
    /// train.yaml's randomisation at its full ranges.
    pub randomization: Randomization,
    pub draws: u64,
    pub threads: usize,
    /// Run only these groups ([`GROUPS`]); empty: all.
    pub only: Vec<String>,
}

impl Plan {
    fn cases(&self) -> Vec<Case> {
        let mut cases: Vec<Case> = (0..self.models.len()).flat_map(|model| COMMANDS.map(|command| Case::Nominal { command, model })).collect();
        for command in COMMANDS {
            cases.extend((1..=self.draws).map(|seed| Case::Randomised { command, seed }));
            cases.extend((1..=(self.draws / 4).max(1)).map(|seed| Case::Noisy { command, seed }));
        }
        for mode in PushMode::ALL {
            for direction_deg in [0.0, 90.0, 180.0, 270.0] {
                cases.extend((0..8).map(|instant| Case::Pushed { mode, direction_deg, instant }));
            }
        }
        for lost in [false, true] {
            for mode in [PushMode::SteppingInPlace, PushMode::Walking] {
                cases.extend((0..STOP_INSTANTS).map(|instant| Case::Stop { mode, instant, seed: None, lost }));
                cases.extend((1..=(self.draws / 2).max(1)).map(|seed| Case::Stop { mode, instant: seed as usize % STOP_INSTANTS, seed: Some(seed), lost }));
            }
        }
        cases.extend((1..=self.draws).map(|seed| Case::Stand { seed }));
        for (from, to) in STEERING {
            cases.extend((0..STEER_INSTANTS).map(|instant| Case::Steer { from, to, instant }));
        }
        cases.retain(|c| self.only.is_empty() || self.only.iter().any(|g| g == c.group()));
        cases
    }

    /// The randomisation of a noisy case: nominal physics, twice the training's gyro noise
    /// and bias.
    fn noise(&self) -> Randomization {
        let nominal = self.randomization.at_level(0.0);
        Randomization {
            imu_gyro_noise_radps: 2.0 * self.randomization.imu_gyro_noise_radps,
            imu_gyro_bias_radps: 2.0 * self.randomization.imu_gyro_bias_radps,
            initial_joint_noise: 0.0,
            ..nominal
        }
    }

    /// Every case, on `threads` threads (one env per model and thread, reused).
    pub fn run(&self, model: &[u8]) -> Result<Vec<Outcome>, TrainError> {
        let cases = self.cases();
        let next = AtomicUsize::new(0);
        let results: Vec<Result<Vec<(usize, Outcome)>, TrainError>> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..self.threads.max(1))
                .map(|_| {
                    scope.spawn(|| {
                        let mut envs = self.models.iter().map(|m| L04Env::new(&self.params_dir, m)).collect::<Result<Vec<_>, _>>()?;
                        let mut mlp = Mlp::from_bytes(model)?;
                        let mut done = Vec::new();
                        loop {
                            let i = next.fetch_add(1, Ordering::Relaxed);
                            let Some(case) = cases.get(i) else { break };
                            done.push((i, self.run_case(case, &mut envs, &mut mlp)?));
                        }
                        Ok(done)
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().expect("benchmark thread")).collect()
        });
        let mut all = Vec::with_capacity(cases.len());
        for r in results {
            all.extend(r?);
        }
        all.sort_by_key(|(i, _)| *i);
        Ok(all.into_iter().map(|(_, o)| o).collect())
    }

    fn run_case(&self, case: &Case, envs: &mut [L04Env], mlp: &mut Mlp) -> Result<Outcome, TrainError> {
        let settle_then = |command| [Segment { command, seconds: SETTLE_S }, Segment { command, seconds: MEASURE_S }];
        let label = |c: [f64; 3]| format!("{:+.2} {:+.2} {:+.2}", c[0], c[1], c[2]);
        // A fall in the settle leaves only the settle's figures: those are judged (they fell).
        let measured = |figures: Vec<Evaluation>| *figures.last().expect("one per segment walked");
        match *case {
            Case::Nominal { command, model } => {
                let env = &mut envs[model];
                env.nominal();
                let e = measured(run_schedule(env, Some(mlp), &settle_then(command), 1, None)?);
                let group = if model == 0 { "nominal".to_owned() } else { format!("sim2sim:{}", file_name(&self.models[model])) };
                Ok(Outcome { group, what: label(command), seed: 1, figures: Some(e), survived: !e.fell, misses: Bands::default().misses(&e) })
            }
            Case::Steer { from, to, instant } => {
                let env = &mut envs[0];
                env.nominal();
                let lead_s = STEER_LEAD_S + instant as f64 / STEER_INSTANTS as f64;
                let schedule = [Segment { command: from, seconds: lead_s }, Segment { command: to, seconds: STEER_HOLD_S }];
                let figures = run_schedule(env, Some(mlp), &schedule, 1, None)?;
                let fell = figures.iter().any(|e| e.fell);
                Ok(Outcome {
                    group: "steering".into(),
                    what: format!("{} -> {}", label(from), label(to)),
                    seed: instant as u64,
                    figures: figures.last().copied(),
                    survived: !fell,
                    misses: vec![],
                })
            }
            Case::Randomised { command, seed } => {
                let e = measured(run_schedule(&mut envs[0], Some(mlp), &settle_then(command), seed, Some(&self.randomization))?);
                Ok(Outcome { group: "randomised".into(), what: label(command), seed, figures: Some(e), survived: !e.fell, misses: vec![] })
            }
            Case::Noisy { command, seed } => {
                let e = measured(run_schedule(&mut envs[0], Some(mlp), &settle_then(command), seed, Some(&self.noise()))?);
                Ok(Outcome { group: "noisy".into(), what: label(command), seed, figures: Some(e), survived: !e.fell, misses: vec![] })
            }
            Case::Stop { mode, instant, seed, lost } => {
                let env = &mut envs[0];
                let period = env.params().gait.feedforward().period_s;
                let at_s = SETTLE_S + period * instant as f64 / STOP_INSTANTS as f64;
                let stand_s = 3.0;
                match seed {
                    Some(seed) => {
                        let r = Randomization { push_probability: 0.0, ..self.randomization.clone() };
                        env.randomize(&r, &mut l04_math::SeededRng::new(seed), at_s + stand_s + 2.0);
                    }
                    None => env.nominal(),
                }
                let cause = if lost { StopCause::PolicyLost { policy_timeout_s: POLICY_TIMEOUT_S } } else { StopCause::Stand };
                let s = crate::eval::run_stop(env, mlp, mode.command(), cause, at_s, stand_s, seed.unwrap_or(1))?;
                let what = format!("{} at phase {:.2}", mode.name(), s.phase);
                let misses = match (s.fell, s.stopped_after_s.is_nan()) {
                    (false, _) => vec![],
                    (true, true) => vec!["fell before gait stood".to_owned()],
                    (true, false) => {
                        vec![format!("fell {:.2} s into pd's stand (stood {:.2} s after the request)", s.fell_in_stand_after_s, s.stopped_after_s)]
                    }
                };
                let group = case.group();
                Ok(Outcome { group: group.into(), what, seed: seed.unwrap_or(instant as u64), figures: None, survived: !s.fell, misses })
            }
            Case::Stand { seed } => {
                let env = &mut envs[0];
                let r = Randomization { push_probability: 0.0, ..self.randomization.clone() };
                env.randomize(&r, &mut l04_math::SeededRng::new(seed), STAND_S + 2.0);
                env.reset_standing(1)?;
                let up = stand_until(env, Some(mlp), STAND_S)?;
                let mut misses = if up { vec![] } else { vec![format!("fell after {:.2} s", env.time_s())] };
                // Unpushed, a catch is a false alarm (the stand should hold without a step).
                if env.catches() > 0 {
                    misses.push(format!("stepped to catch itself {} times", env.catches()));
                }
                Ok(Outcome { group: case.group().into(), what: "pd stand".into(), seed, figures: None, survived: up && env.catches() == 0, misses })
            }
            Case::Pushed { mode, direction_deg, instant } => {
                let env = &mut envs[0];
                env.nominal();
                let period = env.params().gait.feedforward().period_s;
                // The push lands a settle after the start, at one of eight instants over a cycle.
                let at_s = SETTLE_S + period * instant as f64 / 8.0;
                let angle = direction_deg.to_radians();
                env.set_pushes(vec![l04_fake_hw::Push { time_s: at_s, duration_s: PUSH_S, force_n: [PUSH_N * angle.cos(), PUSH_N * angle.sin(), 0.0] }]);
                let seconds = SETTLE_S + 5.0;
                let (survived, figures) = if mode == PushMode::Standing {
                    env.reset_standing(1)?;
                    (stand_until(env, Some(mlp), seconds)?, None)
                } else {
                    let e = measured(run_schedule(env, Some(mlp), &[Segment { command: mode.command(), seconds }], 1, None)?);
                    (!e.fell, Some(e))
                };
                env.nominal();
                let what = format!("{} from {direction_deg:.0} deg, instant {instant}/8", mode.name());
                Ok(Outcome { group: "pushed".into(), what, seed: instant as u64, figures, survived, misses: vec![] })
            }
        }
    }
}

fn file_name(p: &Path) -> String {
    p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned())
}

/// The report: one line per nominal (and sim2sim) command, one per command of the survival
/// groups, one per push mode; then whether each target is met.
pub fn table(outcomes: &[Outcome], draws: u64) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| group | command (vx vy wz) | vx | vy | wz | drift m | 1 s wz std | in-step wz rms | clearance mm | mean abs da | > 10 Hz | CoT | verdict |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for o in outcomes.iter().filter(|o| o.group == "nominal" || o.group.starts_with("sim2sim")) {
        let e = o.figures.expect("walked");
        let verdict = if o.misses.is_empty() { "met".to_owned() } else { o.misses.join("; ") };
        let _ = writeln!(
            s,
            "| {} | {} | {:+.3} | {:+.3} | {:+.3} | {:.2} | {:.3} | {:.3} | {:.0} | {:.4} | {:.1e} | {:.2} | {} |",
            o.group,
            o.what,
            e.mean_velocity[0],
            e.mean_velocity[1],
            e.mean_velocity[2],
            e.drift_m,
            e.yaw_rate_1s_std,
            e.yaw_swing_radps,
            1e3 * e.foot_clearance_m,
            e.mean_action_change,
            e.high_frequency_energy,
            e.cost_of_transport,
            verdict
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "| group | command | survived | share | target |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    for (group, target) in [("randomised", 0.97), ("noisy", 0.95)] {
        for c in COMMANDS {
            let what = format!("{:+.2} {:+.2} {:+.2}", c[0], c[1], c[2]);
            let of: Vec<&Outcome> = outcomes.iter().filter(|o| o.group == group && o.what == what).collect();
            if of.is_empty() {
                continue;
            }
            let up = of.iter().filter(|o| o.survived).count();
            let share = up as f64 / of.len().max(1) as f64;
            let verdict = if share >= target { "met" } else { "missed" };
            let _ = writeln!(s, "| {group} | {what} | {up}/{} | {:.0} % | ≥ {:.0} %: {verdict} |", of.len(), 100.0 * share, 100.0 * target);
        }
    }
    for mode in PushMode::ALL {
        let of: Vec<&Outcome> = outcomes.iter().filter(|o| o.group == "pushed" && o.what.starts_with(mode.name())).collect();
        if of.is_empty() {
            continue;
        }
        let up = of.iter().filter(|o| o.survived).count();
        let share = up as f64 / of.len().max(1) as f64;
        let verdict = if share >= 0.9 { "met" } else { "missed" };
        let _ = writeln!(s, "| pushed {PUSH_N:.0} N | {} | {up}/{} | {:.0} % | ≥ 90 %: {verdict} |", mode.name(), of.len(), 100.0 * share);
    }
    for (group, label) in [
        ("stops", "stops (/l04/stand)"),
        ("stops randomised", "stops, randomised physics"),
        ("policy lost", "policy killed"),
        ("policy lost randomised", "policy killed, randomised physics"),
    ] {
        for mode in [PushMode::SteppingInPlace, PushMode::Walking] {
            let of: Vec<&Outcome> = outcomes.iter().filter(|o| o.group == group && o.what.starts_with(mode.name())).collect();
            if of.is_empty() {
                continue; // not run (--only)
            }
            let up = of.iter().filter(|o| o.survived).count();
            let verdict = if up == of.len() { "met" } else { "missed" };
            let _ = writeln!(s, "| {label} | {} | {up}/{} | {:.0} % | no fall: {verdict} |", mode.name(), of.len(), 100.0 * up as f64 / of.len().max(1) as f64);
        }
    }
    let mut changes: Vec<&str> = outcomes.iter().filter(|o| o.group == "steering").map(|o| o.what.as_str()).collect();
    changes.dedup();
    for what in changes {
        let of: Vec<&Outcome> = outcomes.iter().filter(|o| o.group == "steering" && o.what == what).collect();
        let up = of.iter().filter(|o| o.survived).count();
        let verdict = if up == of.len() { "met" } else { "missed" };
        let _ = writeln!(s, "| steering, nominal | {what} | {up}/{} | {:.0} % | no fall: {verdict} |", of.len(), 100.0 * up as f64 / of.len().max(1) as f64);
    }
    let stands: Vec<&Outcome> = outcomes.iter().filter(|o| o.group == "stand randomised").collect();
    let up = stands.iter().filter(|o| o.survived).count();
    let verdict = if up == stands.len() { "met" } else { "missed" };
    if !stands.is_empty() {
        let _ = writeln!(
            s,
            "| pd's stand {STAND_S:.0} s, randomised physics | standing | {up}/{} | {:.0} % | no fall: {verdict} |",
            stands.len(),
            100.0 * up as f64 / stands.len().max(1) as f64
        );
    }
    let _ = writeln!(s, "\n({draws} randomised draws per command, {} noisy; nominal: {SETTLE_S} s settle, then {MEASURE_S} s measured)", (draws / 4).max(1));
    s
}

/// Every outcome as one CSV row.
pub fn csv(outcomes: &[Outcome]) -> String {
    let mut s = String::from(
        "group,what,seed,survived,walked_s,vx,vy,wz,drift_m,yaw_rate_1s_std,yaw_swing_radps,foot_clearance_m,mean_action_change,high_frequency_energy,cost_of_transport,tracking_rms_hips_rad,tracking_rms_rods_m,misses\n",
    );
    for o in outcomes {
        let f = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
        let e = o.figures;
        s += &format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},\"{}\"\n",
            o.group,
            o.what,
            o.seed,
            o.survived,
            f(e.map(|e| e.walked_s)),
            f(e.map(|e| e.mean_velocity[0])),
            f(e.map(|e| e.mean_velocity[1])),
            f(e.map(|e| e.mean_velocity[2])),
            f(e.map(|e| e.drift_m)),
            f(e.map(|e| e.yaw_rate_1s_std)),
            f(e.map(|e| e.yaw_swing_radps)),
            f(e.map(|e| e.foot_clearance_m)),
            f(e.map(|e| e.mean_action_change)),
            f(e.map(|e| e.high_frequency_energy)),
            f(e.map(|e| e.cost_of_transport)),
            f(e.map(|e| e.tracking_rms.hips_rad)),
            f(e.map(|e| e.tracking_rms.rods_m)),
            o.misses.join("; ").replace('"', "'"),
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::TrackingRms;

    fn walked(command: [f64; 3], v: [f64; 3]) -> Evaluation {
        Evaluation {
            command,
            walked_s: 20.0,
            fell: false,
            mean_velocity: v,
            drift_m: 1.0,
            mean_action_change: 0.0,
            high_frequency_energy: 0.0,
            tracking_rms: TrackingRms::default(),
            yaw_rate_1s_std: 0.01,
            yaw_swing_radps: 0.2,
            foot_clearance_m: 0.03,
            cost_of_transport: 1.0,
        }
    }

    #[test]
    fn the_bands_take_the_larger_of_the_share_and_the_floor_and_bound_the_unasked_axes() {
        let b = Bands::default();
        assert!(b.misses(&walked([0.3, 0.0, 0.0], [0.26, 0.0, 0.0])).is_empty(), "13 % slow is inside 15 %");
        assert_eq!(b.misses(&walked([0.3, 0.0, 0.0], [0.25, 0.0, 0.0])).len(), 1, "17 % slow");
        // At 0.15 m/s the floor (0.03) is larger than 15 % (0.0225).
        assert!(b.misses(&walked([0.15, 0.0, 0.0], [0.125, 0.0, 0.0])).is_empty());
        assert_eq!(b.misses(&walked([0.15, 0.0, 0.0], [0.115, 0.0, 0.0])).len(), 1);
        assert_eq!(b.misses(&walked([0.3, 0.0, 0.0], [0.3, 0.06, 0.0])).len(), 1, "unasked vy");
        assert_eq!(b.misses(&walked([0.0, 0.2, 0.0], [0.0, 0.2, -0.06])).len(), 1, "unasked wz");
        assert_eq!(b.misses(&walked([0.0, 0.0, -0.6], [0.0, 0.0, -0.5])).len(), 1, "0.1 short of 0.6 > 0.09");
        let swinging = Evaluation { yaw_rate_1s_std: 0.2, ..walked([0.3, 0.0, 0.0], [0.3, 0.0, 0.0]) };
        assert_eq!(b.misses(&swinging).len(), 1, "the heading swings");
        let zero = Evaluation { drift_m: 0.2, ..walked([0.0; 3], [0.0; 3]) };
        assert_eq!(b.misses(&zero).len(), 1, "drift");
        let fell = Evaluation { fell: true, ..walked([0.3, 0.0, 0.0], [0.3, 0.0, 0.0]) };
        assert!(b.misses(&fell)[0].starts_with("fell"));
    }

    #[test]
    fn the_steering_group_changes_every_pair_at_every_instant_and_only_selects_it() {
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
        let randomization = crate::config::TrainConfig::load(&root.join("params/train.yaml")).unwrap().randomization;
        let plan = Plan {
            params_dir: root.join("params"),
            models: vec![root.join("models/l04.xml")],
            randomization,
            draws: 4,
            threads: 1,
            only: vec!["steering".into()],
        };
        let cases = plan.cases();
        assert_eq!(cases.len(), STEERING.len() * STEER_INSTANTS);
        for (from, to) in STEERING {
            let instants: Vec<usize> = cases
                .iter()
                .filter_map(|c| match *c {
                    Case::Steer { from: f, to: t, instant } if (f, t) == (from, to) => Some(instant),
                    _ => None,
                })
                .collect();
            assert_eq!(instants, (0..STEER_INSTANTS).collect::<Vec<_>>(), "{from:?} -> {to:?}");
        }
        assert!(GROUPS.contains(&"steering"));
    }
}
