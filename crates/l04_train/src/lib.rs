//! # l04_train — learning the PFRL policy on the code the robot runs
//!
//! [`env::L04Env`] is one training environment: the MuJoCo model of params/ (`l04_sim`),
//! stepped at 1 kHz by the deployment's own logic types — `l04_gait::GaitNode` (phase clock,
//! feedforward + residual, virtual-leg IK, 4 Hz filter), `l04_pd::PdNode` (PD law, effort
//! clamp, the mode machine and its fall detector) — and observed at 40 Hz by the policy
//! node's `Observer` (params/policy.yaml's layout, command smoothing, action mapping). The
//! per-tick order is the composed chain's: pd at slot k uses the IMU of k and gait's target
//! of k−1. Nothing of the control path is re-implemented here.

pub mod adam;
pub mod benchmark;
pub mod config;
pub mod curves;
pub mod env;
pub mod eval;
pub mod ppo;
pub mod reward;
pub mod trainer;
