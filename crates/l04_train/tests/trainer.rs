//! The training loop on the real model and params/: reproducible from its seed, and what it
//! exports is a policy the deployed node accepts.

use std::path::PathBuf;

use l04_train::config::TrainConfig;
use l04_train::trainer::Trainer;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn small(seed: u64) -> Trainer {
    let mut cfg = TrainConfig::load(&root().join("params/train.yaml")).unwrap();
    (cfg.seed, cfg.envs, cfg.threads, cfg.steps_per_env) = (seed, 4, 2, 8);
    Trainer::new(cfg, &root().join("params"), &root().join("models/l04.xml")).unwrap()
}

#[test]
fn one_seed_one_run_and_the_export_passes_the_contract() {
    let (mut a, mut b, mut c) = (small(3), small(3), small(4));
    for _ in 0..2 {
        let (sa, sb) = (a.iterate().unwrap(), b.iterate().unwrap());
        assert_eq!(sa.step_terms, sb.step_terms, "same seed, different rollouts");
        c.iterate().unwrap();
    }
    let (ea, eb, ec) = (a.export().unwrap(), b.export().unwrap(), c.export().unwrap());
    assert_eq!(ea, eb, "same seed, different networks");
    assert_ne!(ea, ec, "the seed changes nothing: the test could not fail");
    // The deployed check: contract metadata equal to params/, sizes 40 -> 6.
    let params = l04_params::Params::load(&root().join("params")).unwrap();
    let policy = l04_params::load_policy(&root().join("params"), &params.robot).unwrap();
    let mlp = l04_policy::Mlp::from_bytes(&ea).unwrap();
    let status =
        l04_policy::contract::check(&mlp, &policy.contract(&params.robot, &params.gait, &params.hardware), policy.observation.size(), l04_math::ACTION_SIZE)
            .unwrap();
    assert_eq!(status, l04_policy::ContractStatus::Matches);
}

#[test]
fn staggered_first_episodes_time_out_across_the_episode_not_all_at_its_end() {
    // Half an episode's steps: unstaggered, only a fall ends an episode that early.
    let first_iteration = |stagger: bool| {
        let mut cfg = TrainConfig::load(&root().join("params/train.yaml")).unwrap();
        (cfg.seed, cfg.envs, cfg.threads, cfg.steps_per_env, cfg.episode_s) = (5, 8, 2, 20, 1.0);
        cfg.stagger_episodes = stagger;
        let stats = Trainer::new(cfg, &root().join("params"), &root().join("models/l04.xml")).unwrap().iterate().unwrap();
        stats.episodes - stats.falls
    };
    assert_eq!(first_iteration(false), 0, "an episode timed out before its end");
    let timed_out = first_iteration(true);
    assert!((1..8).contains(&timed_out), "{timed_out} of 8 staggered episodes timed out in half an episode");
}
