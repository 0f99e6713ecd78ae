//! # l04_policy — exported policies
//!
//! [`Mlp`] loads an ONNX MLP actor (as `torch.onnx.export` and `tools/export_policy.py`
//! write it) into fixed matrices and runs it without allocating; unsupported graphs are
//! refused with the operator or shape that is wrong. [`contract::check`] compares the model's
//! `l04.*` metadata with the deployment's params. The ONNX schema subset is [`onnx`].

pub mod contract;
pub mod export;
pub mod mlp;
pub mod onnx;

pub use contract::{ContractError, ContractStatus};
pub use mlp::{Activation, Mlp, PolicyError};
