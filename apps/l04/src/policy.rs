//! `l04 policy`: look at an exported model and check it against params/ before it runs.

use std::io::{BufRead, Write};
use std::path::PathBuf;

use clap::{Args, Subcommand};
use l04_math::ACTION_SIZE;
use l04_params::Params;
use l04_policy::{ContractStatus, Mlp};

#[derive(Subcommand)]
pub enum PolicyCommand {
    /// Inputs, outputs, layers, metadata, and the contract check against params/.
    Inspect { model: PathBuf },
    /// The contract params/ expect, as JSON (for tools/export_policy.py --contract).
    Contract,
    /// One action row per observation row: CSV in (FILE or - for stdin), CSV out.
    Eval(EvalArgs),
}

#[derive(Args)]
pub struct EvalArgs {
    model: PathBuf,
    /// Observations, one comma-separated row each.
    #[arg(long)]
    obs: PathBuf,
}

#[derive(Debug, thiserror::Error)]
pub enum PolicyCliError {
    #[error(transparent)]
    Policy(#[from] l04_policy::PolicyError),
    #[error(transparent)]
    Contract(#[from] l04_policy::ContractError),
    #[error(transparent)]
    Params(#[from] l04_params::ParamsError),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("observation row {row}: {problem}")]
    Row { row: usize, problem: String },
}

pub fn run(params: &Params, dir: &std::path::Path, command: PolicyCommand) -> Result<(), PolicyCliError> {
    let policy = l04_params::load_policy(dir, &params.robot)?;
    let contract = policy.contract(&params.robot, &params.gait, &params.hardware);
    match command {
        PolicyCommand::Contract => {
            println!("{}", serde_json::to_string_pretty(&contract).expect("strings"));
            Ok(())
        }
        PolicyCommand::Inspect { model } => {
            let mlp = Mlp::load(&model)?;
            println!("model     {}", model.display());
            println!("producer  {}", mlp.producer);
            println!("input     `{}` [1, {}]", mlp.input_name, mlp.input_size);
            println!("output    `{}` [1, {}]", mlp.output_name, mlp.output_size);
            println!("layers    {}  activations {:?}", mlp.widths.iter().map(ToString::to_string).collect::<Vec<_>>().join("-"), mlp.activations);
            println!("kernel    {}", if mlp.uses_fma() { "avx2+fma" } else { "portable" });
            for (k, v) in &mlp.metadata {
                println!("metadata  {k} = {v}");
            }
            match l04_policy::contract::check(&mlp, &contract, policy.observation.size(), ACTION_SIZE)? {
                ContractStatus::Matches => println!("contract  OK: matches params/ ({} observations -> {} actions)", mlp.input_size, mlp.output_size),
                ContractStatus::SizesOnly => println!(
                    "contract  WARNING: the model carries no l04.* metadata; only the sizes ({} -> {}) could be checked",
                    mlp.input_size, mlp.output_size
                ),
            }
            Ok(())
        }
        PolicyCommand::Eval(args) => {
            let mut mlp = Mlp::load(&args.model)?;
            let obs_path = args.obs.clone();
            let io = move |source| PolicyCliError::Io { path: obs_path.clone(), source };
            let reader: Box<dyn BufRead> = if args.obs.as_os_str() == "-" {
                Box::new(std::io::stdin().lock())
            } else {
                Box::new(std::io::BufReader::new(std::fs::File::open(&args.obs).map_err(io.clone())?))
            };
            let mut out = vec![0.0f64; mlp.output_size];
            let stdout = std::io::stdout();
            let mut w = stdout.lock();
            for (row, line) in reader.lines().enumerate() {
                let line = line.map_err(io.clone())?;
                if line.trim().is_empty() {
                    continue;
                }
                let obs: Vec<f64> = line
                    .split(',')
                    .map(|v| v.trim().parse::<f64>())
                    .collect::<Result<_, _>>()
                    .map_err(|e| PolicyCliError::Row { row: row + 1, problem: e.to_string() })?;
                mlp.run_f64(&obs, &mut out).map_err(|e| PolicyCliError::Row { row: row + 1, problem: e.to_string() })?;
                let text: Vec<String> = out.iter().map(|v| format!("{v}")).collect();
                writeln!(w, "{}", text.join(",")).map_err(|source| PolicyCliError::Io { path: "stdout".into(), source })?;
            }
            Ok(())
        }
    }
}
