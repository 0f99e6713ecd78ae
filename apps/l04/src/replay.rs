//! `l04 bag replay-policy BAG MODEL`: the recorded observations' inputs of a run (gait state,
//! joint state, IMU, command) through MODEL again, each answer compared with the
//! recorded `/policy/action` ([`l04_policy_node::replay`]). Exit 1 when any step differs by
//! more than `--tolerance` (default 0: bit for bit, what a sim run gives).

use std::path::PathBuf;

use clap::Args;
use l04_bag::{BagMessage, BagReader, MessageFilter};
use l04_policy_node::replay::{Recorded, Replay, ReplayReport};

use crate::bag::BagCliError;

#[derive(Args)]
pub struct ReplayArgs {
    /// The bag directory (recorded with the policy running: /policy/action and its inputs).
    pub bag: PathBuf,
    /// The exported policy to replay; its contract must match params/ (as the node checks).
    pub model: PathBuf,
    /// The namespace the suite ran in (its topics: NS/gait/state, NS/policy/action, ...).
    #[arg(long, default_value = "/")]
    pub namespace: String,
    /// Largest accepted |recorded − replayed| per action element (0: bit for bit).
    #[arg(long, default_value_t = 0.0)]
    pub tolerance: f64,
    /// How many differing steps to print.
    #[arg(long, default_value_t = 10)]
    pub show: usize,
}

/// The policy node's topics, relative to its namespace, in the order of [`decode`].
const TOPICS: [&str; 5] = ["joint_states", "imu/data", "cmd_vel", "gait/state", "policy/action"];

fn decode(kind: usize, m: &BagMessage) -> Result<Recorded, l04_bag::BagError> {
    Ok(match kind {
        0 => Recorded::JointState(m.decode()?),
        1 => Recorded::Imu(m.decode()?),
        2 => Recorded::Command(m.decode()?),
        3 => Recorded::Gait(m.decode()?),
        _ => Recorded::Action(m.decode()?),
    })
}

pub fn replay_policy(args: ReplayArgs, params_dir: PathBuf) -> Result<(), BagCliError> {
    if !(args.tolerance.is_finite() && args.tolerance >= 0.0) {
        return Err(BagCliError::Arg("tolerance", ">= 0", args.tolerance));
    }
    let params = l04_params::Params::load(&params_dir)?;
    let mut policy = l04_params::load_policy(&params_dir, &params.robot)?;
    policy.params.model_file = args.model.clone();
    let (mlp, _status) = l04_policy_node::load_checked(&params, &policy)?;
    let mut replay = Replay::new(l04_policy_node::PolicyNode::new(&params, policy, mlp));

    let ns = args.namespace.trim_end_matches('/');
    let names: Vec<String> = TOPICS.iter().map(|t| format!("{ns}/{t}")).collect();
    let reader = BagReader::open(&args.bag)?;
    let recorded: Vec<&str> = reader.metadata().topics.iter().map(|t| t.topic.name.as_str()).collect();
    for needed in [&names[3], &names[4]] {
        if !recorded.contains(&needed.as_str()) {
            return Err(BagCliError::NoSuchTopic(needed.clone(), recorded.join(", ")));
        }
    }
    // The recorded actions first (they carry each step's command), then the inputs.
    let (inputs, actions) = names.split_at(4);
    for topics in [actions, inputs] {
        for m in reader.messages_with(&MessageFilter { topics: Some(topics.to_vec()), ..MessageFilter::default() })? {
            let m = m?;
            let kind = names.iter().position(|n| *n == m.topic.name).expect("the filter's topics");
            replay.feed(decode(kind, &m)?);
        }
    }
    let report = replay.finish();
    print!("{}", report_text(&report, &args));
    let passed = if args.tolerance == 0.0 { report.bit_identical() } else { report.within(args.tolerance) };
    if passed { Ok(()) } else { Err(BagCliError::ReplayDiffers { differing: report.differences.len(), compared: report.compared }) }
}

fn report_text(r: &ReplayReport, args: &ReplayArgs) -> String {
    let mut s = format!(
        "replayed {} policy steps of {} through {}\n  compared {}, identical bit for bit {}, max |recorded - replayed| {:e}, skipped on both sides {}\n",
        r.steps,
        args.bag.display(),
        args.model.display(),
        r.compared,
        r.identical,
        r.max_abs_difference,
        r.skipped_both
    );
    if !r.differences.is_empty() {
        s += &format!("  {} steps differ; the first {}:\n", r.differences.len(), args.show.min(r.differences.len()));
        for d in r.differences.iter().take(args.show) {
            let rec = d.recorded.map_or("none recorded".to_owned(), |a| format!("{a:?}"));
            let rep = match &d.replayed {
                Ok(a) => format!("{a:?}"),
                Err(why) => format!("nothing ({why})"),
            };
            s += &format!("    tick {}: recorded {rec}\n              replayed {rep}\n", d.gait_tick);
        }
    }
    s
}
