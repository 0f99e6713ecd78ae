//! `l04-train` (also `l04 train`): PFRL training with params/train.yaml. One progress line
//! per iteration; `OUT/progress.csv` (the learning curve), `OUT/curves.png` (it, plotted) and
//! `OUT/policy.onnx` (the deployable actor, contract included) written as it goes.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use l04_train::config::TrainConfig;
use l04_train::eval::{HIGH_FREQUENCY_HZ, Segment, TraceRow, evaluate_schedule};
use l04_train::trainer::Trainer;

#[derive(Parser)]
#[command(name = "l04-train", version, about = "PFRL training on the deployment code (MuJoCo, gait, pd, the policy's observation)")]
struct Cli {
    /// Training configuration.
    #[arg(long, default_value = "params/train.yaml")]
    config: PathBuf,
    /// Robot description directory.
    #[arg(long, default_value = "params")]
    params_dir: PathBuf,
    /// MJCF model.
    #[arg(long, default_value = "models/l04.xml")]
    model: PathBuf,
    /// Output directory (progress.csv, policy.onnx).
    #[arg(long, default_value = "runs/latest")]
    out: PathBuf,
    /// Override train.yaml's iteration count.
    #[arg(long)]
    iterations: Option<u32>,
    /// Export policy.onnx (also kept as OUT/exports/policy_NNNNN.onnx) and a checkpoint
    /// (OUT/checkpoint) every N iterations and at the end.
    #[arg(long, default_value_t = 25)]
    export_every: u32,
    /// Continue from a checkpoint directory (networks, Adam's moments, normalisers, log-std,
    /// learning rate, iteration). The environments start fresh episodes.
    #[arg(long, value_name = "DIR", conflicts_with = "init_actor")]
    resume: Option<PathBuf>,
    /// Fine-tune: start the actor (its weights and observation normalisation) from this
    /// exported policy; the critic, log-std and optimiser start fresh, and the first
    /// --critic-warmup iterations train the critic only.
    #[arg(long, value_name = "ONNX")]
    init_actor: Option<PathBuf>,
    /// With --init-actor: iterations that update the critic only (default: train.yaml's
    /// `host_run.critic_warmup`).
    #[arg(long, requires = "init_actor")]
    critic_warmup: Option<u32>,
    /// With --init-actor: continue the recipe at this iteration (its stages and randomisation
    /// level as there), e.g. the iteration the actor was exported at; --iterations is then
    /// the last iteration (1500 adds 300 to an actor of iteration 1200). Default: train.yaml's
    /// `host_run.iterations`, so --init-actor of a --host-run's policy is the recipe's second
    /// run.
    #[arg(long, requires = "init_actor")]
    at_iteration: Option<u32>,
    /// Train the recipe's first run (train.yaml's `host_run`: its iterations and delay range)
    /// with pd's loop on the host; --params-dir must say so (hardware.yaml `driver_pd: false`).
    #[arg(long, conflicts_with = "init_actor")]
    host_run: bool,
    /// Do not train: evaluate this exported policy (or `none`: the feedforward alone) at each
    /// of the walking tests' commands (20 s each) and print the figures.
    #[arg(long, value_name = "ONNX")]
    eval: Option<PathBuf>,
    /// With --eval: these commands "VX VY WZ" instead of the walking tests' (repeatable).
    #[arg(long = "command", value_name = "\"VX VY WZ\"", value_parser = parse_command, allow_hyphen_values = true)]
    commands: Vec<[f64; 3]>,
    /// With --eval: seconds per command.
    #[arg(long, default_value_t = 20.0, value_parser = parse_seconds)]
    seconds: f64,
    /// With --eval: walk the commands one after another in one episode (as a user steering
    /// would) instead of one fresh episode each.
    #[arg(long)]
    sequence: bool,
    /// With --eval: also write every policy step (time, command, velocity, yaw rate, roll,
    /// pitch, leg lengths, the network's output) as CSV here.
    #[arg(long, value_name = "FILE", requires = "eval")]
    trace: Option<PathBuf>,
    /// With --eval: the gait's seed (its first-swing draw) and, with --randomize, the physics'.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// With --eval: physics drawn from --config's randomisation scaled to this level (0
    /// nominal, 1 the full ranges: friction, masses, COM, latency, motor strength, IMU noise
    /// and bias, maybe a push) instead of nominal physics.
    #[arg(long, value_name = "LEVEL", value_parser = parse_level)]
    randomize: Option<f64>,
    /// Do not train: run the policy benchmark on this exported policy (the nominal command
    /// grid with its bands, randomised physics, pushes, observation noise, sim2sim) and print
    /// the table; minutes on two cores.
    #[arg(long, value_name = "ONNX", conflicts_with = "eval")]
    benchmark: Option<PathBuf>,
    /// Do not train: average these exports of one run (stochastic weight averaging over its
    /// last exports, which swing around a common point) into --average-out.
    #[arg(long, value_name = "ONNX", num_args = 2.., conflicts_with_all = ["eval", "benchmark"], requires = "average_out")]
    average: Vec<PathBuf>,
    /// With --average: the ONNX file to write.
    #[arg(long, value_name = "ONNX")]
    average_out: Option<PathBuf>,
    /// With --benchmark: seeded draws of the randomisation per command (a quarter as many
    /// for the observation noise).
    #[arg(long, default_value_t = 64)]
    draws: u64,
    /// With --benchmark: MJCF variants for the sim2sim cases (repeatable).
    #[arg(long, value_name = "MJCF")]
    sim2sim: Vec<PathBuf>,
    /// With --benchmark: also write every case as CSV here.
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// With --benchmark: worker threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// With --benchmark: only this group of cases (repeatable): nominal, sim2sim, randomised,
    /// pushed, noisy, stops, "stops randomised", "stand randomised".
    #[arg(long, value_name = "GROUP", value_parser = clap::builder::PossibleValuesParser::new(l04_train::benchmark::GROUPS))]
    only: Vec<String>,
}

fn parse_level(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if (0.0..=1.0).contains(&v) => Ok(v),
        _ => Err(format!("`{s}`: a level in [0, 1] expected")),
    }
}

fn parse_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("`{s}`: a positive number of seconds expected")),
    }
}

fn parse_command(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s.split_whitespace().map(|x| x.parse::<f64>().map_err(|e| format!("`{x}`: {e}"))).collect::<Result<_, _>>()?;
    match v[..] {
        [vx, vy, wz] if v.iter().all(|x| x.is_finite()) => Ok([vx, vy, wz]),
        _ => Err(format!("`{s}`: three finite numbers \"VX VY WZ\" expected")),
    }
}

/// The commands the walking tests use (issue 7): forward, turning, in place.
const EVAL_COMMANDS: [[f64; 3]; 3] = [[0.3, 0.0, 0.0], [0.0, 0.0, 0.4], [0.0, 0.0, 0.0]];

fn eval(cli: &Cli, model: &std::path::Path) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let bytes = if model.as_os_str() == "none" { None } else { Some(std::fs::read(model)?) };
    let commands = if cli.commands.is_empty() { EVAL_COMMANDS.to_vec() } else { cli.commands.clone() };
    let segments: Vec<Segment> = commands.iter().map(|&command| Segment { command, seconds: cli.seconds }).collect();
    let physics = cli.randomize.map(|level| TrainConfig::load(&cli.config).map(|c| c.randomization.at_level(level))).transpose()?;
    let mut trace = Vec::new();
    let figures = if cli.sequence {
        evaluate_schedule(&cli.params_dir, &cli.model, bytes.as_deref(), &segments, cli.seed, physics.as_ref(), Some(&mut trace))?
    } else {
        let mut figures = Vec::new();
        for (k, segment) in segments.iter().enumerate() {
            let mut rows = Vec::new();
            figures.extend(evaluate_schedule(&cli.params_dir, &cli.model, bytes.as_deref(), &[*segment], cli.seed, physics.as_ref(), Some(&mut rows))?);
            trace.extend(rows.into_iter().map(|r| TraceRow { segment: k, ..r }));
        }
        figures
    };
    if let Some(path) = &cli.trace {
        let lines: Vec<String> = std::iter::once(TraceRow::CSV_HEADER.to_string()).chain(trace.iter().map(TraceRow::csv)).collect();
        std::fs::write(path, lines.join("\n") + "\n")?;
    }
    for e in figures {
        println!(
            "command {:?}: walked {:.2} s{}, mean vx {:.3} m/s, vy {:.3} m/s, wz {:.3} rad/s, drift {:.2} m, mean |a_t - a_t-1| {:.4}, joint-target energy > {} Hz {:.2e}, tracking rms hips {:.4} rad rods {:.2} mm",
            e.command,
            e.walked_s,
            if e.fell { " (fell)" } else { "" },
            e.mean_velocity[0],
            e.mean_velocity[1],
            e.mean_velocity[2],
            e.drift_m,
            e.mean_action_change,
            HIGH_FREQUENCY_HZ,
            e.high_frequency_energy,
            e.tracking_rms.hips_rad,
            1e3 * e.tracking_rms.rods_m
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn benchmark(cli: &Cli, model: &std::path::Path) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    use l04_train::benchmark::{Plan, csv, table};
    let bytes = std::fs::read(model)?;
    let plan = Plan {
        params_dir: cli.params_dir.clone(),
        models: std::iter::once(cli.model.clone()).chain(cli.sim2sim.iter().cloned()).collect(),
        randomization: TrainConfig::load(&cli.config)?.randomization.at_level(1.0),
        draws: cli.draws,
        threads: cli.threads,
        only: cli.only.clone(),
    };
    let started = std::time::Instant::now();
    let outcomes = plan.run(&bytes)?;
    print!("{}", table(&outcomes, cli.draws));
    println!("{} cases in {:.0} s", outcomes.len(), started.elapsed().as_secs_f64());
    if let Some(path) = &cli.csv {
        std::fs::write(path, csv(&outcomes))?;
    }
    Ok(())
}

fn average(models: &[PathBuf], out: &std::path::Path) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let parts = models
        .iter()
        .map(|path| l04_policy::export::onnx_to_mlp(&std::fs::read(path)?).map_err(|e| format!("{}: {e}", path.display()).into()))
        .collect::<Result<Vec<_>, Box<dyn std::error::Error + Send + Sync>>>()?;
    let mut averaged = l04_policy::export::average(&parts)?;
    let names: Vec<String> = models.iter().map(|p| p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned())).collect();
    averaged.metadata.insert("l04_train.averaged_from".into(), names.join(" "));
    std::fs::write(out, averaged.to_onnx())?;
    println!("{}: the average of {} exports", out.display(), models.len());
    Ok(())
}

fn run(cli: Cli) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    if let Some(model) = &cli.eval {
        return eval(&cli, model);
    }
    if let Some(model) = &cli.benchmark {
        return benchmark(&cli, model);
    }
    if let Some(out) = &cli.average_out {
        return average(&cli.average, out);
    }
    let mut cfg = TrainConfig::load(&cli.config)?;
    if cli.host_run {
        if l04_params::Params::load(&cli.params_dir)?.hardware.params.driver_pd {
            return Err(format!("--host-run trains with pd's loop on the host, but {}/hardware.yaml has driver_pd: true", cli.params_dir.display()).into());
        }
        cfg = cfg.host_run_config();
    }
    let host_run = cfg.host_run.clone();
    if let Some(n) = cli.iterations {
        cfg.iterations = n;
    }
    std::fs::create_dir_all(&cli.out)?;
    let iterations = cfg.iterations;
    let mut trainer = Trainer::new(cfg, &cli.params_dir, &cli.model)?;
    if let Some(dir) = &cli.resume {
        let restored = trainer.learner.load(dir)?;
        trainer.iteration = std::fs::read_to_string(dir.join("iteration"))?.trim().parse()?;
        println!("resumed from {} at iteration {}", dir.display(), trainer.iteration);
        if restored == l04_train::ppo::Restored::WithoutOptimizer {
            eprintln!("warning: {} holds no optimiser state (an older checkpoint): Adam's moments restart", dir.display());
        }
    }
    if let Some(path) = &cli.init_actor {
        let parts = l04_policy::export::onnx_to_mlp(&std::fs::read(path)?).map_err(|e| format!("{}: {e}", path.display()))?;
        let changed: Vec<String> = trainer.contract().iter().filter(|(k, v)| parts.metadata.get(*k) != Some(*v)).map(|(k, _)| k.clone()).collect();
        // The normaliser as if measured over a run's worth of samples: the fine-tune's own
        // rollouts move it, slowly.
        trainer.learner.warm_start_actor(&parts, 1e6)?;
        let at = cli.at_iteration.unwrap_or(host_run.iterations);
        let warmup = cli.critic_warmup.unwrap_or(host_run.critic_warmup);
        trainer.iteration = at;
        trainer.critic_only_until = at + warmup;
        println!("fine-tuning {} from iteration {at} (critic only for {warmup} iterations); contract keys that params/ changes: {changed:?}", path.display());
    }
    let csv_path = cli.out.join("progress.csv");
    let fresh = cli.resume.is_none() || !csv_path.exists();
    let mut csv = std::fs::OpenOptions::new().create(true).append(!fresh).write(true).truncate(fresh).open(&csv_path)?;
    if fresh {
        writeln!(
            csv,
            "iteration,steps_total,wall_s,steps_per_s,reward,r_linear_velocity,r_yaw_rate,r_stability,r_leg_length,episodes,falls,episode_steps,surrogate,value_loss,entropy,smooth_temporal,smooth_spatial,smooth_three,smooth_value,kl,learning_rate,randomization_level,symmetry"
        )?;
    }
    let started = std::time::Instant::now();
    let mut total = 0usize;
    println!(
        "{:>5} {:>9} {:>7} {:>11} {:>7}  {:>6} {:>6} {:>6} {:>6}  {:>6} {:>5}  {:>8} {:>8} {:>7} {:>5}",
        "iter", "steps", "st/s", "collect/upd", "reward", "r_lin", "r_yaw", "r_stab", "r_leg", "ep_len", "falls", "surr", "v_loss", "kl", "dr"
    );
    while trainer.iteration < iterations {
        let s = trainer.iterate()?;
        total += s.steps;
        let t = &s.step_terms;
        let u = &s.update;
        println!(
            "{:>5} {:>9} {:>7.0} {:>5.1}/{:<5.1} {:>7.3}  {:>6.3} {:>6.3} {:>6.3} {:>6.3}  {:>6.1} {:>5}  {:>8.4} {:>8.4} {:>7.4} {:>5.2}",
            trainer.iteration,
            total,
            s.steps_per_s,
            s.collect_s,
            s.update_s,
            t.total(),
            t.linear_velocity,
            t.yaw_rate,
            t.stability,
            t.leg_length,
            s.mean_episode_steps,
            s.falls,
            u.surrogate,
            u.value,
            u.kl,
            s.randomization_level
        );
        writeln!(
            csv,
            "{},{},{:.1},{:.1},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            trainer.iteration,
            total,
            started.elapsed().as_secs_f64(),
            s.steps_per_s,
            t.total(),
            t.linear_velocity,
            t.yaw_rate,
            t.stability,
            t.leg_length,
            s.episodes,
            s.falls,
            s.mean_episode_steps,
            u.surrogate,
            u.value,
            u.entropy,
            u.smooth_temporal,
            u.smooth_spatial,
            u.smooth_three,
            u.smooth_value,
            u.kl,
            u.learning_rate,
            s.randomization_level,
            u.symmetry
        )?;
        if trainer.iteration % cli.export_every == 0 || trainer.iteration == iterations {
            let bytes = trainer.export()?;
            std::fs::write(cli.out.join("policy.onnx"), &bytes)?;
            // Every export is kept (a few hundred kB each): comparisons at equal budgets need them.
            let exports = cli.out.join("exports");
            std::fs::create_dir_all(&exports)?;
            std::fs::write(exports.join(format!("policy_{:05}.onnx", trainer.iteration)), &bytes)?;
            csv.flush()?;
            let progress = l04_train::curves::Progress::read(&csv_path, "run")?;
            l04_train::curves::write(&[progress], &cli.out.join("curves.png"))?;
            let checkpoint = cli.out.join("checkpoint");
            trainer.learner.save(&checkpoint)?;
            std::fs::write(checkpoint.join("iteration"), trainer.iteration.to_string())?;
        }
    }
    if total == 0 {
        // Nothing trained (a resume at its last iteration): export the checkpoint's actor
        // with the contract of today's params/.
        std::fs::write(cli.out.join("policy.onnx"), trainer.export()?)?;
    }
    println!("done: {total} steps in {:.0} s; {}", started.elapsed().as_secs_f64(), cli.out.join("policy.onnx").display());
    Ok(())
}
