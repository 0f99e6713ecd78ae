//! `l04-curves RUN... --out PNG`: the learning curves of training runs (their
//! `progress.csv`), overlaid for comparison, one colour per run.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use l04_train::curves::{self, Progress};

#[derive(Parser)]
#[command(name = "l04-curves", version, about = "Plot the learning curves of training runs (progress.csv) to one PNG")]
struct Cli {
    /// Run directories (each holds progress.csv); the legend uses their names.
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// Output PNG.
    #[arg(long, default_value = "curves.png")]
    out: PathBuf,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let runs: Result<Vec<Progress>, _> = cli
        .runs
        .iter()
        .map(|dir| Progress::read(&dir.join("progress.csv"), &dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into_owned())))
        .collect();
    match runs.and_then(|runs| curves::write(&runs, &cli.out).map(|()| runs)) {
        Ok(runs) => {
            for run in &runs {
                let s = run.last("steps_total").unwrap_or(f64::NAN);
                let ep = run.last("episode_steps").unwrap_or(f64::NAN) / 40.0;
                println!("{}: {s:.0} steps, last episode length {ep:.2} s", run.label);
            }
            println!("wrote {}", cli.out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
