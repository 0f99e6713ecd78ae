//! `l04`: the bring-up CLI for engineers at the robot. Every command reads `params/` (or
//! `--params DIR`, or `$L04_PARAMS_DIR`) and calls the shared math crate; nothing here
//! computes kinematics of its own.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

mod bag;
mod plot;
mod policy;
mod preflight;
mod replay;
mod ros;
mod router;

use clap::{Args, Parser, Subcommand};
use l04_math::{Feedforward, FootPlacement, LowerBodyJoints, LowerJoint, PerSide, Side};
use l04_params::Params;
use serde_json::{Map, Value, json};

#[derive(Parser)]
#[command(name = "l04", version, about = "L04 bring-up tools: kinematics, gait tables, params checks, MJCF generation")]
struct Cli {
    /// Directory with robot.yaml and gait.yaml [default: $L04_PARAMS_DIR or ./params]
    #[arg(long, global = true, value_name = "DIR")]
    params: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

/// Two kinds of command: those that load params/ first and those that talk to running nodes,
/// read files or run a sibling binary (the nodes they talk to loaded their own params).
#[derive(Subcommand)]
enum Command {
    #[command(flatten)]
    WithParams(ParamsCommand),
    #[command(flatten)]
    Standalone(StandaloneCommand),
}

#[derive(Subcommand)]
enum ParamsCommand {
    /// Validate the params files; names the file, key and problem of every error.
    CheckParams,
    /// Forward kinematics: lower-body joints -> foot points F (paper frame), JSON on stdout.
    Fk(FkArgs),
    /// Inverse kinematics: foot placement (paper frame) -> joints, JSON on stdout.
    Ik(IkArgs),
    /// One or more gait periods of feedforward targets and their IK joints, CSV on stdout.
    Gait(GaitArgs),
    /// What the mechanism lets the feet do without slipping: stance width on flat ground,
    /// the sideways speed it allows, the turn the shared hip yaw allows.
    Reach(ReachArgs),
    /// Write the MJCF and the URDF generated from robot.yaml (or check the committed ones).
    GenModel(GenModelArgs),
    /// Before the motors are enabled: params, policy contract, hardware topics at rate, IMU
    /// reads gravity, joints in range, e-stop answers. Exit 1 with the list of failures.
    Preflight(preflight::PreflightArgs),
    /// Exported policies: inspect, contract, eval.
    #[command(subcommand)]
    Policy(policy::PolicyCommand),
}

#[derive(Subcommand)]
enum StandaloneCommand {
    /// Ask the running suite's pd node for a mode (calls /l04/{stand,walk,damp,estop}, std_srvs/Trigger).
    Mode(ros::ModeArgs),
    /// Print the running suite's mode, base height, tilt, speed and node rates once a second.
    Watch(ros::WatchArgs),
    /// Publish a velocity command on /cmd_vel at a rate (as `ros2 topic pub -r 10 /cmd_vel ...`).
    CmdVel(ros::CmdVelArgs),
    /// PFRL training (runs `l04-train`, built with the simulator: cargo build --release -p l04_train).
    #[command(disable_help_flag = true)]
    Train {
        /// Passed to l04-train (--config params/train.yaml, --out DIR, --iterations N, --help).
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// rosbag2 bags (the recorder's): info, repair after a kill, play with recorded timing,
    /// replay the policy offline against its recorded actions.
    #[command(subcommand)]
    Bag(bag::BagCommand),
    /// PNG figures of a recorded run: commanded vs measured velocity, height, roll/pitch,
    /// joint targets vs measured, torques vs limits, loop period and per-hop latency.
    Plot(plot::PlotArgs),
    /// PNG frames of a recorded run drawn by MuJoCo, and a contact sheet (runs `l04-render`,
    /// built with GL: cargo build --release -p l04_render --features render).
    #[command(disable_help_flag = true)]
    Render {
        /// Passed to l04-render (BAG --out DIR --fps F --start-s S --duration-s D, --help).
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// The Zenoh router for RMW_IMPLEMENTATION=rmw_zenoh_cpp (params/zenoh.yaml's router.listen).
    Router(router::RouterArgs),
}

#[derive(Args)]
struct FkArgs {
    /// Joint values as NAME=VALUE (rad or m), starting from the default stance; repeatable.
    #[arg(long = "joint", value_name = "NAME=VALUE", value_parser = parse_assignment)]
    joints: Vec<(String, f64)>,
}

#[derive(Args)]
struct IkArgs {
    /// Left foot x (m, forward) [default: stance]
    #[arg(long, allow_negative_numbers = true)]
    x_l: Option<f64>,
    /// Right foot x (m, forward) [default: stance]
    #[arg(long, allow_negative_numbers = true)]
    x_r: Option<f64>,
    /// Shared lateral position of the feet's midpoint (m, left) [default: stance]
    #[arg(long, allow_negative_numbers = true)]
    y: Option<f64>,
    /// Left foot depth below the COM (m, Z down) [default: stance]
    #[arg(long, allow_negative_numbers = true)]
    z_l: Option<f64>,
    /// Right foot depth below the COM (m, Z down) [default: stance]
    #[arg(long, allow_negative_numbers = true)]
    z_r: Option<f64>,
    /// Shared hip yaw (rad, left positive) [default: 0]
    #[arg(long, allow_negative_numbers = true)]
    yaw: Option<f64>,
}

#[derive(Args)]
struct GaitArgs {
    /// Number of gait periods to print.
    #[arg(long, default_value_t = 1)]
    periods: u32,
    /// Sample rate of the table [default: the policy rate from gait.yaml, where the IK runs]
    #[arg(long, value_name = "HZ")]
    rate: Option<f64>,
    /// Which foot swings first [default: the rule in gait.yaml, with a straight command]
    #[arg(long, value_enum)]
    first: Option<FirstFoot>,
}

#[derive(Args)]
struct ReachArgs {
    /// Largest body roll to consider (rad; pd calls a tilt of 0.6 rad a fall)
    #[arg(long, default_value_t = 0.2)]
    body_roll_max: f64,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum FirstFoot {
    Left,
    Right,
}

#[derive(Args)]
struct GenModelArgs {
    /// The MJCF (fake_hw, the trainer).
    #[arg(short, long, default_value = "models/l04.xml")]
    output: PathBuf,
    /// The URDF (robot_state_publisher, RViz, Foxglove).
    #[arg(long, default_value = "models/l04.urdf")]
    urdf: PathBuf,
    /// Do not write: exit with an error if a file differs from what params/ generates.
    #[arg(long)]
    check: bool,
}

#[derive(Debug, thiserror::Error)]
enum CliError {
    #[error(transparent)]
    Params(#[from] l04_params::ParamsError),
    #[error("unknown joint `{0}` (lower-body joints: {1})")]
    UnknownJoint(String, String),
    #[error(transparent)]
    Ik(#[from] l04_math::IkError),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{0} is out of date: run `l04 gen-model` and commit the result")]
    ModelOutOfDate(PathBuf),
    #[error("no stance stands with a body roll within ±{0} rad (the legs cannot both reach the ground)")]
    NoStance(f64),
    #[error("--rate must be finite and > 0, got {0}")]
    Rate(f64),
    #[error("writing to stdout: {0}")]
    Stdout(#[from] std::io::Error),
    #[error(transparent)]
    Ros(#[from] ros::RosError),
    #[error(transparent)]
    Policy(#[from] policy::PolicyCliError),
    #[error(transparent)]
    Preflight(#[from] preflight::PreflightError),
    #[error("{program} exited with {code}")]
    Sibling { program: &'static str, code: i32 },
    #[error(transparent)]
    Bag(#[from] bag::BagCliError),
    #[error(transparent)]
    Router(#[from] l04_ros::ShellError),
}

fn parse_assignment(s: &str) -> Result<(String, f64), String> {
    let (name, value) = s.split_once('=').ok_or_else(|| format!("`{s}` is not NAME=VALUE"))?;
    let value: f64 = value.trim().parse().map_err(|e| format!("`{value}`: {e}"))?;
    if !value.is_finite() {
        return Err(format!("`{s}`: value must be finite"));
    }
    Ok((name.trim().to_owned(), value))
}

fn main() -> ExitCode {
    tracing_subscriber::fmt().with_writer(std::io::stderr).with_env_filter(l04_ros::log_filter(None)).init();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<(), CliError> {
    let dir = cli.params.unwrap_or_else(l04_params::default_params_dir);
    match cli.command {
        Command::Standalone(command) => standalone(command, dir),
        Command::WithParams(command) => {
            let params = Params::load(&dir)?;
            with_params(command, &params, &dir)
        }
    }
}

fn standalone(command: StandaloneCommand, dir: PathBuf) -> Result<(), CliError> {
    match command {
        StandaloneCommand::Train { args } => sibling("l04-train", "cargo build --release -p l04_train", &args),
        StandaloneCommand::Render { args } => sibling("l04-render", "cargo build --release -p l04_render --features render", &args),
        StandaloneCommand::Mode(args) => Ok(ros::mode(args)?),
        StandaloneCommand::Watch(args) => Ok(ros::watch(args)?),
        StandaloneCommand::CmdVel(args) => Ok(ros::cmd_vel(args)?),
        StandaloneCommand::Bag(command) => Ok(bag::run(command, dir)?),
        StandaloneCommand::Plot(args) => Ok(plot::plot(args, dir)?),
        StandaloneCommand::Router(args) => Ok(router::router(args, &dir)?),
    }
}

fn with_params(command: ParamsCommand, params: &Params, dir: &Path) -> Result<(), CliError> {
    match command {
        ParamsCommand::CheckParams => {
            let r = &params.robot;
            let g = &params.gait;
            println!(
                "params OK ({}): {} joints, {} Hz hardware / {} Hz policy (every {} ticks), stance foot depth {:.4} m",
                dir.display(),
                r.joints().len(),
                g.params.rates.hardware_hz,
                g.params.rates.policy_hz,
                g.decimation,
                g.feedforward().z_max_m
            );
            Ok(())
        }
        ParamsCommand::Fk(args) => fk(params, args),
        ParamsCommand::Ik(args) => ik(params, args),
        ParamsCommand::Gait(args) => gait(params, args),
        ParamsCommand::Reach(args) => reach(params, args),
        ParamsCommand::GenModel(args) => gen_model(params, args),
        ParamsCommand::Policy(command) => Ok(policy::run(params, dir, command)?),
        ParamsCommand::Preflight(args) => Ok(preflight::run(params, dir, args)?),
    }
}

/// `l04 train ...` runs `l04-train ...`, `l04 render ...` runs `l04-render ...`: they link
/// MuJoCo (and GL), which the robot build of this CLI must not; they sit next to `l04` in
/// target/release (or on PATH).
fn sibling(program: &'static str, build: &str, args: &[String]) -> Result<(), CliError> {
    let next_to_us = std::env::current_exe().ok().and_then(|p| p.parent().map(|d| d.join(program))).filter(|p| p.exists());
    let path = next_to_us.unwrap_or_else(|| PathBuf::from(program));
    let status = std::process::Command::new(&path)
        .args(args)
        .status()
        .map_err(|source| CliError::Io { path: path.clone(), source: std::io::Error::new(source.kind(), format!("{source} (build it: {build})")) })?;
    if status.success() { Ok(()) } else { Err(CliError::Sibling { program, code: status.code().unwrap_or(1) }) }
}

fn print_json(value: &Value) -> Result<(), CliError> {
    let mut out = std::io::stdout().lock();
    serde_json::to_writer_pretty(&mut out, value).map_err(std::io::Error::from)?;
    writeln!(out)?;
    Ok(())
}

fn joints_json(joints: &LowerBodyJoints) -> Value {
    let map: Map<String, Value> = LowerJoint::ALL.iter().map(|&j| (j.name().to_owned(), json!(joints.get(j)))).collect();
    Value::Object(map)
}

fn fk(params: &Params, args: FkArgs) -> Result<(), CliError> {
    let robot = &params.robot;
    let mut joints = robot.default_lower();
    for (name, value) in args.joints {
        let role = LowerJoint::ALL
            .iter()
            .copied()
            .find(|j| j.name() == name)
            .ok_or_else(|| CliError::UnknownJoint(name.clone(), LowerJoint::ALL.map(|j| j.name()).join(", ")))?;
        joints.set(role, value);
    }
    let model = robot.leg_model();
    let legs = model.forward(&joints);
    print_json(&json!({
        "frame": "paper: origin at the COM point, x forward, y left, z down (m, rad)",
        "joints": joints_json(&joints),
        "left": legs.left,
        "right": legs.right,
        "placement": model.forward_placement(&joints),
    }))
}

/// The split pairs give both legs one roll and one yaw: the legs stay parallel, so a foot
/// lands at a width from the other that only the roll changes (second order), and both feet
/// always point the same way.
fn reach(params: &Params, args: ReachArgs) -> Result<(), CliError> {
    let model = params.robot.leg_model();
    let limits = model.limits();
    let width = model.ground_stance_width_range_m(args.body_roll_max, 61).ok_or(CliError::NoStance(args.body_roll_max))?;
    let period_s = params.gait.feedforward().period_s;
    // Walking sideways, one foot steps out to the widest stance, the other in to the narrowest: one width change per cycle.
    let sideways_mps = width.width() / period_s;
    println!(
        "stance width on flat ground (hip roll {:+.2}..{:+.2} rad, body roll within ±{:.2} rad): {:.4}..{:.4} m, a change of {:.1} mm",
        limits.hip_roll_rad.min,
        limits.hip_roll_rad.max,
        args.body_roll_max,
        width.min,
        width.max,
        1e3 * width.width()
    );
    println!("sideways without slipping: at most {:.1} mm per {period_s} s gait cycle = {sideways_mps:.3} m/s", 1e3 * width.width());
    println!(
        "turning: both feet always point the same way (one hip yaw for both, {:+.2}..{:+.2} rad): the body turns that far over its feet; every sustained turn twists a loaded foot on the ground",
        limits.hip_yaw_rad.min, limits.hip_yaw_rad.max
    );
    Ok(())
}

fn ik(params: &Params, args: IkArgs) -> Result<(), CliError> {
    let model = params.robot.leg_model();
    let stance = model.forward_placement(&params.robot.default_lower());
    let target = FootPlacement {
        x_m: PerSide::new(args.x_l.unwrap_or(stance.x_m.left), args.x_r.unwrap_or(stance.x_m.right)),
        y_m: args.y.unwrap_or(stance.y_m),
        z_m: PerSide::new(args.z_l.unwrap_or(stance.z_m.left), args.z_r.unwrap_or(stance.z_m.right)),
        yaw_rad: args.yaw.unwrap_or(0.0),
    };
    let solution = model.inverse(&target)?;
    if solution.clamped.any() {
        tracing::warn!(clamped = ?solution.clamped, "target outside the workspace: clamped to the nearest reachable point");
    }
    print_json(&json!({
        "frame": "paper: origin at the COM point, x forward, y left, z down (m, rad)",
        "target": target,
        "joints": joints_json(&solution.joints),
        "clamped": solution.clamped,
        "any_clamped": solution.clamped.any(),
        "reached": solution.reached,
    }))
}

fn gait(params: &Params, args: GaitArgs) -> Result<(), CliError> {
    let rates = params.gait.params.rates;
    let rate = args.rate.unwrap_or(f64::from(rates.policy_hz));
    if !(rate.is_finite() && rate > 0.0) {
        return Err(CliError::Rate(rate));
    }
    let ff_params = *params.gait.feedforward();
    let first = match args.first {
        Some(FirstFoot::Left) => Side::Left,
        Some(FirstFoot::Right) => Side::Right,
        None => ff_params.first_swing.resolve(0.0, 0.0, 0.0),
    };
    let model = params.robot.leg_model();
    let mut ff = Feedforward::new(ff_params).expect("validated by l04_params");
    ff.start(first);
    let dt = 1.0 / rate;
    let rows = (f64::from(args.periods) * ff_params.period_s * rate).round() as u64;
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let joint_cols: Vec<&str> = LowerJoint::ALL.iter().map(|j| j.name()).collect();
    writeln!(out, "t_s,phase,x_l_m,x_r_m,y_m,z_l_m,z_r_m,yaw_rad,clamped,{}", joint_cols.join(","))?;
    let mut sample = ff.sample();
    for k in 0..rows {
        let ik = model.inverse(&sample.placement)?;
        let p = sample.placement.to_array();
        write!(out, "{:.4},{:.4}", k as f64 * dt, sample.phase)?;
        // `+ 0.0` prints −0.0 (from atan2 of a signed zero) as 0.
        for v in p {
            write!(out, ",{:.6}", v + 0.0)?;
        }
        write!(out, ",{}", u8::from(ik.clamped.any()))?;
        for v in ik.joints.to_array() {
            write!(out, ",{:.6}", v + 0.0)?;
        }
        writeln!(out)?;
        sample = ff.step(dt);
    }
    out.flush()?;
    Ok(())
}

fn gen_model(params: &Params, args: GenModelArgs) -> Result<(), CliError> {
    for (path, text) in [(args.output, l04_model::generate_mjcf(&params.robot)), (args.urdf, l04_model::generate_urdf(&params.robot))] {
        let io = |source| CliError::Io { path: path.clone(), source };
        if args.check {
            if std::fs::read_to_string(&path).map_err(io)? != text {
                return Err(CliError::ModelOutOfDate(path));
            }
            println!("{} matches params/", path.display());
        } else {
            std::fs::write(&path, text).map_err(io)?;
            println!("wrote {}", path.display());
        }
    }
    Ok(())
}
