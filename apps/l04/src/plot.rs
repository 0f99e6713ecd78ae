//! `l04 plot BAG --out DIR`: the figures a locomotion engineer looks at first, as PNGs
//! (crates/l04_plot: plotters, embedded font, no Python):
//! - `base.png`: commanded vs measured forward speed and yaw rate, base height, roll and
//!   pitch;
//! - `joints.png`: each lower-body joint's target vs measured position;
//! - `torques.png`: each lower-body joint's applied effort (`/joint_states`) against its robot.yaml limit;
//! - `timing.png`: the 1 kHz loop period as the recorder saw it (histogram) and the
//!   per-hop latency state → target (gait), state → effort (pd), state → motor command
//!   (bridge), by the recorder's receive times.
//!
//! Time is the bag's: seconds from its first message (receive time). The commanded velocity
//! is the command each policy step observed (`/policy/action`), the measured one the
//! simulator's truth (`/sim/odom`, base frame) or, on the robot, absent. A figure whose topics
//! are not in the bag is left out and said so.

use std::collections::HashMap;
use std::path::PathBuf;

use clap::Args;
use l04_bag::{BagMessage, BagReader};
use l04_msgs::l04_msgs::{JointEfforts, JointTargets, MotorCommand, PolicyAction};
use l04_msgs::nav_msgs::Odometry;
use l04_msgs::sensor_msgs::{Imu, JointState};
use l04_plot::{Panel, Series, write_panels};

use crate::bag::BagCliError;

#[derive(Args)]
pub struct PlotArgs {
    /// The bag directory.
    pub bag: PathBuf,
    /// Where the PNGs go (created).
    #[arg(long, default_value = "plots")]
    pub out: PathBuf,
    /// The namespace the suite ran in.
    #[arg(long, default_value = "/")]
    pub namespace: String,
}

/// Everything the figures need, gathered in one pass over the bag.
#[derive(Default)]
struct Gathered {
    commanded: Vec<(f64, [f64; 3])>,
    odom: Vec<(f64, [f64; 3], f64)>,
    roll_pitch: Vec<(f64, f64, f64)>,
    measured: Vec<(f64, Vec<f64>)>,
    targets: Vec<(f64, Vec<f64>)>,
    efforts: Vec<(f64, Vec<f64>)>,
    /// Receive time (s) of each topic's message answering hardware tick k.
    state_at: HashMap<u64, f64>,
    target_at: Vec<(u64, f64)>,
    effort_at: Vec<(u64, f64)>,
    command_at: Vec<(u64, f64)>,
    state_receive_s: Vec<f64>,
}

pub fn plot(args: PlotArgs, params_dir: PathBuf) -> Result<(), BagCliError> {
    let params = l04_params::Params::load(&params_dir)?;
    let robot = &params.robot;
    let hz = params.gait.params.rates.hardware_hz;
    let reader = BagReader::open(&args.bag)?;
    let ns = args.namespace.trim_end_matches('/');
    let name = |t: &str| format!("{ns}/{t}");
    let t0 = reader.metadata().starting_time_ns;
    let secs = |m: &BagMessage| (m.log_time.saturating_sub(t0)) as f64 * 1e-9;
    let mut g = Gathered::default();
    for m in reader.messages()? {
        let m = m?;
        let t = secs(&m);
        let topic = m.topic.name.as_str();
        if topic == name("policy/action") {
            let a: PolicyAction = m.decode()?;
            g.commanded.push((t, a.command));
        } else if topic == name("sim/odom") {
            let o: Odometry = m.decode()?;
            let v = &o.twist.twist;
            g.odom.push((t, [v.linear.x, v.linear.y, v.angular.z], o.pose.pose.position.z));
        } else if topic == name("imu/data") {
            let imu: Imu = m.decode()?;
            if let Some(s) = l04_ros::convert::imu_sample(&imu) {
                let (roll, pitch) = l04_math::roll_pitch(&s.orientation);
                g.roll_pitch.push((t, roll, pitch));
            }
        } else if topic == name("joint_states") {
            let js: JointState = m.decode()?;
            g.state_at.insert(l04_ros::tick_slot(&js.header.stamp, hz), t);
            g.state_receive_s.push(t);
            g.measured.push((t, js.position));
            // What the drivers applied: with the PD in the drivers /joint_efforts holds only the
            // feed-forward.
            g.efforts.push((t, js.effort));
        } else if topic == name("joint_targets") {
            let jt: JointTargets = m.decode()?;
            g.target_at.push((jt.tick, t));
            g.targets.push((t, jt.position));
        } else if topic == name("joint_efforts") {
            let je: JointEfforts = m.decode()?;
            g.effort_at.push((je.tick, t));
        } else if topic == name("hw/motor_command") {
            let mc: MotorCommand = m.decode()?;
            g.command_at.push((mc.tick, t));
        }
    }
    std::fs::create_dir_all(&args.out).map_err(|source| BagCliError::Io { path: args.out.clone(), source })?;
    let lower: Vec<(usize, &str, f64)> =
        robot.lower_canonical_order().iter().map(|&i| (i, robot.joints()[i].name.as_str(), robot.joints()[i].effort_max)).collect();
    let figures: [(&str, Vec<Panel>, usize); 4] = [
        ("base.png", base_panels(&g), 2),
        ("joints.png", joint_panels(&lower, &g.targets, &g.measured, "target", "measured", "position (rad or m)"), 3),
        ("torques.png", torque_panels(&lower, &g.efforts), 3),
        ("timing.png", timing_panels(&g), 2),
    ];
    for (file, panels, columns) in figures {
        let panels: Vec<Panel> = panels.into_iter().filter(|p| p.series.iter().any(|s| !s.points.is_empty())).collect();
        if panels.is_empty() {
            println!("{file}: left out (its topics are not in the bag)");
            continue;
        }
        let path = args.out.join(file);
        write_panels(&path, &panels, columns).map_err(|e| BagCliError::Plot(e.to_string()))?;
        println!("wrote {} ({} panels)", path.display(), panels.len());
    }
    Ok(())
}

fn series(label: &str, points: impl Iterator<Item = (f64, f64)>) -> Series {
    Series { label: label.to_owned(), points: points.collect() }
}

fn panel(title: &str, y_label: &str, series: Vec<Series>) -> Panel {
    Panel { title: title.to_owned(), x_label: "bag time (s)".to_owned(), y_label: y_label.to_owned(), series }
}

fn base_panels(g: &Gathered) -> Vec<Panel> {
    let speed = |k: usize, what: &str| {
        vec![series("commanded (smoothed, policy)", g.commanded.iter().map(|(t, c)| (*t, c[k]))), series(what, g.odom.iter().map(|(t, v, _)| (*t, v[k])))]
    };
    vec![
        panel("forward speed", "m/s", speed(0, "measured (sim truth, base frame)")),
        panel("yaw rate", "rad/s", speed(2, "measured (sim truth)")),
        panel("base height", "m", vec![series("sim truth", g.odom.iter().map(|(t, _, z)| (*t, *z)))]),
        panel(
            "roll and pitch (imu/data)",
            "rad",
            vec![series("roll", g.roll_pitch.iter().map(|(t, r, _)| (*t, *r))), series("pitch", g.roll_pitch.iter().map(|(t, _, p)| (*t, *p)))],
        ),
    ]
}

fn joint_panels(lower: &[(usize, &str, f64)], a: &[(f64, Vec<f64>)], b: &[(f64, Vec<f64>)], la: &str, lb: &str, unit: &str) -> Vec<Panel> {
    let column = |rows: &[(f64, Vec<f64>)], i: usize| rows.iter().filter_map(move |(t, v)| v.get(i).map(|x| (*t, *x))).collect::<Vec<_>>();
    lower
        .iter()
        .map(|&(i, name, _)| {
            panel(name, unit, vec![Series { label: la.to_owned(), points: column(a, i) }, Series { label: lb.to_owned(), points: column(b, i) }])
        })
        .collect()
}

fn torque_panels(lower: &[(usize, &str, f64)], efforts: &[(f64, Vec<f64>)]) -> Vec<Panel> {
    let (t0, t1) = (efforts.first().map_or(0.0, |e| e.0), efforts.last().map_or(0.0, |e| e.0));
    lower
        .iter()
        .map(|&(i, name, limit)| {
            panel(
                name,
                "effort (N·m or N)",
                vec![
                    series("effort (drivers)", efforts.iter().filter_map(|(t, v)| v.get(i).map(|x| (*t, *x)))),
                    series("+limit (robot.yaml)", [(t0, limit), (t1, limit)].into_iter()),
                    series("-limit", [(t0, -limit), (t1, -limit)].into_iter()),
                ],
            )
        })
        .collect()
}

/// Bin centres and counts of `values` in `bins` equal bins over [lo, hi] (outside: the end bins).
pub fn histogram(values: &[f64], lo: f64, hi: f64, bins: usize) -> Vec<(f64, f64)> {
    let width = (hi - lo) / bins as f64;
    let mut counts = vec![0u64; bins];
    for v in values.iter().filter(|v| v.is_finite()) {
        let k = (((v - lo) / width).floor().max(0.0) as usize).min(bins - 1);
        counts[k] += 1;
    }
    counts.iter().enumerate().map(|(k, &c)| (lo + (k as f64 + 0.5) * width, c as f64)).collect()
}

/// Per answer: (time of the state it answers, receive delay after that state, ms).
pub fn hop_latency_ms(state_at: &HashMap<u64, f64>, answers: &[(u64, f64)]) -> Vec<(f64, f64)> {
    answers.iter().filter_map(|(tick, t)| state_at.get(tick).map(|s| (*s, (t - s) * 1e3))).collect()
}

fn timing_panels(g: &Gathered) -> Vec<Panel> {
    let periods_ms: Vec<f64> = g.state_receive_s.windows(2).map(|w| (w[1] - w[0]) * 1e3).collect();
    let hops = [("gait: state -> target", &g.target_at), ("pd: state -> effort", &g.effort_at), ("bridge: state -> motor command", &g.command_at)];
    let mut latency_hist = Vec::new();
    let mut latency_time = Vec::new();
    for (label, answers) in hops {
        let lat = hop_latency_ms(&g.state_at, answers);
        let values: Vec<f64> = lat.iter().map(|p| p.1).collect();
        latency_hist.push(series(label, histogram(&values, 0.0, 2.0, 40).into_iter()));
        latency_time.push(series(label, lat.into_iter()));
    }
    vec![
        Panel {
            title: "joint_states period at the recorder (histogram)".into(),
            x_label: "period (ms)".into(),
            y_label: "samples".into(),
            series: vec![series("joint_states", histogram(&periods_ms, 0.0, 3.0, 60).into_iter())],
        },
        Panel {
            title: "per-hop latency (histogram, receive times)".into(),
            x_label: "ms after the joint state".into(),
            y_label: "messages".into(),
            series: latency_hist,
        },
        panel("per-hop latency over the run", "ms after the joint state", latency_time),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_histogram_counts_every_finite_value_once_and_clamps_the_ends() {
        let h = histogram(&[0.1, 0.2, 0.9, 1.5, -3.0, 7.0, f64::NAN], 0.0, 1.0, 4);
        assert_eq!(h.iter().map(|p| p.1).sum::<f64>(), 6.0);
        assert_eq!(h.iter().map(|p| p.1).collect::<Vec<_>>(), [3.0, 0.0, 0.0, 3.0]);
        assert_eq!(h[0].0, 0.125);
    }

    #[test]
    fn hop_latency_pairs_an_answer_with_the_state_of_its_tick() {
        let states: HashMap<u64, f64> = [(10, 1.000), (11, 1.001)].into_iter().collect();
        let lat = hop_latency_ms(&states, &[(10, 1.0003), (11, 1.0015), (99, 5.0)]);
        assert_eq!(lat.len(), 2, "an answer to an unrecorded state is left out");
        assert!((lat[0].1 - 0.3).abs() < 1e-9 && (lat[1].1 - 0.5).abs() < 1e-9);
    }
}
