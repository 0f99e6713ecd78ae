//! `l04-render BAG --out DIR` (also `l04 render ...`): the recorded run replayed into the MJCF
//! model, one PNG per frame (`frame_00000.png`, ...) and `contact_sheet.png`, a strip of
//! thumbnails spread over the run. Headless: MuJoCo's offscreen renderer on EGL.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use l04_render::{BasePose, Recording, RenderInputError, evenly_spaced};
use l04_sim::L04Sim;
use l04_sim::render::{CameraView, RenderError, RgbImage, SimRenderer};

#[derive(Parser)]
#[command(name = "l04-render", version, about = "Render a recorded run (rosbag2 bag) as PNG frames and a contact sheet")]
struct Cli {
    /// The bag directory.
    bag: PathBuf,
    /// Where the frames go (created).
    #[arg(long, default_value = "frames")]
    out: PathBuf,
    /// Frames per second of robot time.
    #[arg(long, default_value_t = 10.0)]
    fps: f64,
    /// From this many seconds after the first joint state.
    #[arg(long, default_value_t = 0.0)]
    start_s: f64,
    /// Only this many seconds [default: to the end].
    #[arg(long)]
    duration_s: Option<f64>,
    #[arg(long, default_value_t = 640)]
    width: usize,
    #[arg(long, default_value_t = 480)]
    height: usize,
    /// Thumbnails on the contact sheet (0: no sheet).
    #[arg(long, default_value_t = 8)]
    sheet: usize,
    /// Camera distance from the base (m).
    #[arg(long, default_value_t = CameraView::default().distance_m)]
    distance_m: f64,
    /// Camera azimuth around the vertical (degrees, MuJoCo convention: 0 looks along +x).
    #[arg(long, default_value_t = CameraView::default().azimuth_deg, allow_negative_numbers = true)]
    azimuth_deg: f64,
    /// Camera elevation (degrees, negative looks down).
    #[arg(long, default_value_t = CameraView::default().elevation_deg, allow_negative_numbers = true)]
    elevation_deg: f64,
    /// The namespace the suite ran in.
    #[arg(long, default_value = "/")]
    namespace: String,
    /// Directory with robot.yaml [default: $L04_PARAMS_DIR or ./params].
    #[arg(long, value_name = "DIR")]
    params: Option<PathBuf>,
    /// The MJCF model generated from those params.
    #[arg(long, default_value = "models/l04.xml")]
    model: PathBuf,
}

#[derive(Debug, thiserror::Error)]
enum CliError {
    #[error(transparent)]
    Params(#[from] l04_params::ParamsError),
    #[error(transparent)]
    Sim(#[from] l04_sim::SimError),
    #[error(transparent)]
    Input(#[from] RenderInputError),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("the window from {start_s} s holds no frame (the run lasts {duration_s:.2} s)")]
    Empty { start_s: f64, duration_s: f64 },
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .init();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<(), CliError> {
    let params = l04_params::Params::load(&cli.params.clone().unwrap_or_else(l04_params::default_params_dir))?;
    let robot = &params.robot;
    let recording = Recording::read(&cli.bag, robot, &cli.namespace)?;
    let mut sim = L04Sim::load(&cli.model, robot)?;
    let stand = BasePose { position_m: sim.base_position(), quat_wxyz: sim.base_quat_wxyz() };
    let frames = recording.frames(cli.fps, cli.start_s, cli.duration_s, stand)?;
    if frames.is_empty() {
        return Err(CliError::Empty { start_s: cli.start_s, duration_s: recording.duration_s() });
    }
    std::fs::create_dir_all(&cli.out).map_err(|source| CliError::Io { path: cli.out.clone(), source })?;
    let view = CameraView { distance_m: cli.distance_m, azimuth_deg: cli.azimuth_deg, elevation_deg: cli.elevation_deg };
    let mut renderer = SimRenderer::new(&sim, cli.width, cli.height, view)?;
    println!("{} frames at {} fps over {:.2} s of robot time; {}", frames.len(), cli.fps, recording.duration_s(), recording.base_source().describe());

    let picks = evenly_spaced(frames.len(), cli.sheet);
    let mut thumbnails: Vec<RgbImage> = Vec::with_capacity(picks.len());
    let started = std::time::Instant::now();
    for (k, frame) in frames.iter().enumerate() {
        sim.reset_to_stand();
        sim.set_joint_positions(&frame.joints);
        if let Some(base) = frame.base {
            sim.set_base_pose(base.position_m, base.quat_wxyz);
        }
        sim.kinematics();
        let image = renderer.frame(&mut sim)?;
        image.write_png(&cli.out.join(format!("frame_{k:05}.png")))?;
        if picks.contains(&k) {
            thumbnails.push(image.downscaled(2));
        }
    }
    let per_frame_ms = started.elapsed().as_secs_f64() * 1e3 / frames.len() as f64;
    println!("wrote {} frames ({}x{}) to {} ({per_frame_ms:.0} ms per frame)", frames.len(), cli.width, cli.height, cli.out.display());
    if !thumbnails.is_empty() {
        let sheet = RgbImage::strip(&thumbnails);
        let path = cli.out.join("contact_sheet.png");
        sheet.write_png(&path)?;
        let times: Vec<String> = picks.iter().map(|&k| format!("{:.1}", frames[k].t_s)).collect();
        println!("wrote {} ({}x{}: frames at {} s)", path.display(), sheet.width, sheet.height, times.join(", "));
    }
    Ok(())
}
