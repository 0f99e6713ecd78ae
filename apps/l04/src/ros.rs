//! The commands that talk to a running suite over ROS 2 (same domain and discovery range
//! rules as the nodes): `l04 mode` calls the mode services, `l04 watch` prints what the
//! suite is doing once a second. For machines without a ROS 2 install; with one,
//! `ros2 service call /l04/stand std_srvs/srv/Trigger` and `ros2 topic echo /diagnostics` do the same.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use clap::{Args, ValueEnum};
use l04_math::tilt_rad;
use l04_msgs::l04_msgs::ControlMode;
use l04_msgs::nav_msgs::Odometry;
use l04_ros::{NodeShell, RosArgs, ShellError, topics};
use nalgebra::{Quaternion, UnitQuaternion};

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ModeName {
    Stand,
    Walk,
    Damp,
    Estop,
}

#[derive(Args)]
pub struct ModeArgs {
    /// The mode to ask pd for.
    mode: ModeName,
    /// Give up after this many seconds without an answer.
    #[arg(long, default_value_t = 5.0)]
    timeout: f64,
}

#[derive(Args)]
pub struct WatchArgs {
    /// Stop after this many seconds (0: until Ctrl-C).
    #[arg(long, default_value_t = 0.0)]
    seconds: f64,
}

#[derive(Args)]
pub struct CmdVelArgs {
    /// Forward speed (m/s, base frame x).
    #[arg(allow_hyphen_values = true)]
    vx: f64,
    /// Lateral speed (m/s, +y left).
    #[arg(allow_hyphen_values = true)]
    vy: f64,
    /// Yaw rate (rad/s, +z counter-clockwise).
    #[arg(allow_hyphen_values = true)]
    wz: f64,
    /// Messages per second (the policy node holds the last command; see cmd_vel.timeout_s).
    #[arg(long, default_value_t = 10.0)]
    rate: f64,
    /// Stop after this many seconds (0: until Ctrl-C).
    #[arg(long, default_value_t = 0.0)]
    seconds: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum RosError {
    #[error(transparent)]
    Shell(#[from] ShellError),
    #[error("no answer from {0} (is pd running, on this ROS_DOMAIN_ID?)")]
    NoAnswer(String),
    #[error("{service} refused: {message}")]
    Refused { service: String, message: String },
}

pub fn mode(args: ModeArgs) -> Result<(), RosError> {
    let service = match args.mode {
        ModeName::Stand => topics::STAND,
        ModeName::Walk => topics::WALK,
        ModeName::Damp => topics::DAMP,
        ModeName::Estop => topics::ESTOP,
    }
    .ros_name();
    let service = service.as_str();
    let mut shell = NodeShell::new("l04_cli", RosArgs::default())?;
    match shell.call_trigger(service, Duration::from_secs_f64(args.timeout.max(0.1)))? {
        None => Err(RosError::NoAnswer(service.into())),
        Some(response) if !response.success => Err(RosError::Refused { service: service.into(), message: response.message }),
        Some(response) => {
            println!("{service}: {}", response.message);
            Ok(())
        }
    }
}

/// `/cmd_vel` at a rate, as `ros2 topic pub -r 10 /cmd_vel geometry_msgs/msg/Twist ...` does.
pub fn cmd_vel(args: CmdVelArgs) -> Result<(), RosError> {
    use l04_msgs::geometry_msgs::{Twist, Vector3};
    let mut shell = NodeShell::new("l04_cmd_vel", RosArgs::default())?;
    let publisher = shell.advertise(&topics::CMD_VEL)?;
    let twist = Twist { linear: Vector3 { x: args.vx, y: args.vy, z: 0.0 }, angular: Vector3 { x: 0.0, y: 0.0, z: args.wz } };
    let period = Duration::from_secs_f64(1.0 / args.rate.clamp(0.1, 1000.0));
    let started = Instant::now();
    println!("/cmd_vel: vx {} m/s, vy {} m/s, wz {} rad/s at {} Hz", args.vx, args.vy, args.wz, args.rate);
    while shell.running() && (args.seconds <= 0.0 || started.elapsed().as_secs_f64() < args.seconds) {
        // A lost message is replaced by the next one, as with ros2 topic pub.
        publisher.send(twist);
        shell.wait(period);
    }
    Ok(())
}

fn mode_name(code: u8) -> &'static str {
    match code {
        ControlMode::DAMPING => "damping",
        ControlMode::STAND => "stand",
        ControlMode::WALK => "walk",
        ControlMode::ESTOP => "estop",
        ControlMode::STOPPING => "stopping",
        ControlMode::CATCH => "catch",
        _ => "?",
    }
}

pub fn watch(args: WatchArgs) -> Result<(), RosError> {
    let mut shell = NodeShell::new("l04_watch", RosArgs::default())?;
    let diag_sub = shell.subscribe(&topics::DIAGNOSTICS)?;
    let mode_sub = shell.subscribe(&topics::MODE)?;
    let odom_sub = shell.subscribe(&topics::SIM_ODOM)?;
    let started = Instant::now();
    let mut next_print = started + Duration::from_secs(1);
    let mut rates: BTreeMap<String, String> = BTreeMap::new();
    let mut mode = "unknown".to_owned();
    let mut odom: Option<Odometry> = None;
    println!("{:>7}  {:<8} {:>8} {:>7} {:>7} {:>7} {:>7}  node rates (Hz)", "sim s", "mode", "height", "tilt°", "x m", "vx m/s", "wz r/s");
    while shell.running() && (args.seconds <= 0.0 || started.elapsed().as_secs_f64() < args.seconds) {
        shell.wait(Duration::from_millis(100));
        for m in mode_sub.messages() {
            mode = mode_name(m.mode).to_owned();
            println!("mode -> {mode}: {}", m.reason);
        }
        for o in odom_sub.messages() {
            odom = Some(o);
        }
        for d in diag_sub.messages() {
            for s in d.status {
                let node = s.name.trim_end_matches(": loop").to_owned();
                let hz = s.values.iter().find(|kv| kv.key == "rate_hz").map_or("-".to_owned(), |kv| kv.value.clone());
                let flag = if s.level > 0 { format!("!{}", s.message) } else { String::new() };
                rates.insert(node, format!("{hz}{flag}"));
            }
        }
        if Instant::now() >= next_print {
            next_print += Duration::from_secs(1);
            let nan = f64::NAN;
            let (t, h, tilt, x, vx, wz) = odom.as_ref().map_or((nan, nan, nan, nan, nan, nan), |o| {
                let q = &o.pose.pose.orientation;
                let r = UnitQuaternion::from_quaternion(Quaternion::new(q.w, q.x, q.y, q.z));
                let v = &o.twist.twist;
                (o.header.stamp.as_secs_f64(), o.pose.pose.position.z, tilt_rad(&r).to_degrees(), o.pose.pose.position.x, v.linear.x, v.angular.z)
            });
            let nodes: Vec<String> = rates.iter().map(|(n, r)| format!("{n} {r}")).collect();
            println!("{t:>7.2}  {mode:<8} {h:>8.4} {tilt:>7.2} {x:>7.3} {vx:>7.3} {wz:>7.3}  {}", nodes.join(", "));
        }
    }
    Ok(())
}
