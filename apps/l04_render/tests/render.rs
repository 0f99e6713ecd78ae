//! The offscreen renderer on real MuJoCo and a real bag (feature `render`; needs EGL, which
//! launch_scripts/setup_render.sh installs). `launch_scripts/test.sh` runs these with
//! `cargo test -p l04_render --features render`.
#![cfg(feature = "render")]

use std::path::{Path, PathBuf};
use std::process::Command;

use l04_bag::{BagWriter, QosProfile, WriterOptions};
use l04_msgs::builtin_interfaces::Time;
use l04_msgs::geometry_msgs::{Point, Pose, Quaternion};
use l04_msgs::nav_msgs::Odometry;
use l04_msgs::sensor_msgs::JointState;
use l04_msgs::std_msgs::Header;
use l04_sim::L04Sim;
use l04_sim::render::{CameraView, RgbImage, SimRenderer};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn load() -> (l04_params::Params, L04Sim) {
    let params = l04_params::Params::load(&root().join("params")).unwrap();
    let sim = L04Sim::load(&root().join("models/l04.xml"), &params.robot).unwrap();
    (params, sim)
}

/// Mean difference of the central box (a third of each side), where the camera centres the base.
fn centre_diff(a: &RgbImage, b: &RgbImage) -> f64 {
    let crop = |i: &RgbImage| {
        let (x0, y0, w, h) = (i.width / 3, i.height / 3, i.width / 3, i.height / 3);
        let pixels = (y0..y0 + h).flat_map(|y| (x0..x0 + w).flat_map(move |x| i.pixel(x, y))).collect();
        RgbImage { width: w, height: h, pixels }
    };
    crop(a).mean_abs_diff(&crop(b))
}

#[test]
fn a_frame_shows_the_robot_and_a_moved_base_moves_the_floor_under_the_camera() {
    let (_, mut sim) = load();
    let mut renderer = SimRenderer::new(&sim, 160, 120, CameraView::default()).unwrap();
    let standing = renderer.frame(&mut sim).unwrap();
    assert_eq!((standing.width, standing.height, standing.pixels.len()), (160, 120, 160 * 120 * 3));
    let again = standing.mean_abs_diff(&renderer.frame(&mut sim).unwrap());
    assert!(again == 0.0, "one state, one picture, the first frame too (mean difference {again})");

    // The same camera with the robot sunk below the floor: only floor and sky remain.
    let (position, quat) = (sim.base_position(), sim.base_quat_wxyz());
    sim.set_base_pose([position[0], position[1], -3.0], quat);
    sim.kinematics();
    let empty = renderer.frame(&mut sim).unwrap();
    let robot = centre_diff(&standing, &empty);
    assert!(robot > 20.0, "the robot should fill the centre of the frame (mean difference {robot:.1} of 255)");

    // A quarter metre forward: the camera follows, the checkered floor slides under it.
    sim.set_base_pose([position[0] + 0.25, position[1], position[2]], quat);
    sim.kinematics();
    let moved = renderer.frame(&mut sim).unwrap();
    let floor = standing.mean_abs_diff(&moved);
    assert!(floor > 2.0, "the floor should move under a following camera (mean difference {floor:.2})");
    // One whole checker period (1 m) forward: a camera that follows sees the same picture, the
    // robot where it was on the same floor pattern; a fixed camera would see the robot move.
    sim.set_base_pose([position[0] + 1.0, position[1], position[2]], quat);
    sim.kinematics();
    let period = standing.mean_abs_diff(&renderer.frame(&mut sim).unwrap());
    assert!(period < floor / 10.0, "the camera should follow the base (1 m: {period:.3}, 0.25 m: {floor:.3})");
}

/// The run's pose at time `t`: the base 0.5 m/s forward, the left hip swinging ±0.3 rad.
fn pose_at(robot: &l04_params::Robot, t: f64) -> (Vec<f64>, [f64; 3]) {
    let mut q = robot.default_positions();
    let swing = robot.joint_index("hip_pitch_l").unwrap();
    q[swing] += 0.3 * (std::f64::consts::PI * t).sin();
    (q, [0.5 * t, 0.0, 0.85])
}

/// A 2 s walk-like run sampled at 100 Hz, its pose held over each 0.1 s around a multiple of
/// 0.1 s, so that a frame at k · 0.2 s has exactly the pose [`pose_at`] gives (a stamp's
/// rounding cannot pick a neighbour with another pose).
fn write_run(dir: &Path, robot: &l04_params::Robot, with_joint_states: bool) {
    let mut bag = BagWriter::create(dir, WriterOptions::default()).unwrap();
    let joints = bag.add_topic::<JointState>("/joint_states", &[QosProfile::default()]).unwrap();
    let odom = bag.add_topic::<Odometry>("/sim/odom", &[QosProfile::default()]).unwrap();
    let names: Vec<String> = robot.joints().iter().map(|j| j.name.clone()).collect();
    let t0 = 1000.0;
    for k in 0..=200u32 {
        let t = 0.01 * f64::from(k);
        let (position, [x, y, z]) = pose_at(robot, 0.1 * f64::from((k + 5) / 10));
        let log_time = ((t0 + t) * 1e9) as u64;
        let header = Header { stamp: Time::from_secs_f64(t0 + t), frame_id: String::new() };
        if with_joint_states {
            bag.write_message(joints, log_time, &JointState { header: header.clone(), name: names.clone(), position, ..JointState::default() }).unwrap();
        }
        let mut o = Odometry { header: Header { frame_id: "world".into(), ..header }, child_frame_id: "base".into(), ..Odometry::default() };
        o.pose.pose = Pose { position: Point { x, y, z }, orientation: Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 } };
        bag.write_message(odom, log_time, &o).unwrap();
    }
    bag.close().unwrap();
}

/// What the renderer draws for `joints` and a base at `position` (upright), at the CLI's size.
fn draw(sim: &mut L04Sim, renderer: &mut SimRenderer, joints: &[f64], position: [f64; 3]) -> RgbImage {
    sim.reset_to_stand();
    sim.set_joint_positions(joints);
    sim.set_base_pose(position, [1.0, 0.0, 0.0, 0.0]);
    sim.kinematics();
    renderer.frame(sim).unwrap()
}

fn read_png(path: &Path) -> RgbImage {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut pixels = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut pixels).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb, "{}", path.display());
    pixels.truncate(info.buffer_size());
    RgbImage { width: info.width as usize, height: info.height as usize, pixels }
}

/// Writes the run (with or without its joint states) to a bag in a new directory and runs
/// `l04-render` on it at 160×120 with `extra`: the directory (frames in `frames/`) and the run.
fn render_run(with_joint_states: bool, extra: &[&str]) -> (tempfile::TempDir, std::process::Output) {
    let (params, _) = load();
    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("run");
    write_run(&bag, &params.robot, with_joint_states);
    let run = Command::new(env!("CARGO_BIN_EXE_l04-render"))
        .current_dir(root())
        .arg(&bag)
        .arg("--out")
        .arg(tmp.path().join("frames"))
        .args(["--width", "160", "--height", "120"])
        .args(extra)
        .output()
        .unwrap();
    (tmp, run)
}

#[test]
fn l04_render_writes_a_frame_per_period_of_robot_time_and_a_contact_sheet() {
    let (tmp, run) = render_run(true, &["--fps", "5", "--sheet", "4"]);
    let out = tmp.path().join("frames");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(stdout.contains("base pose from sim/odom"), "{stdout}");

    // 2 s at 5 fps: frames at 0, 0.2, ..., 2.0 s.
    let frames: Vec<RgbImage> = (0..11).map(|k| read_png(&out.join(format!("frame_{k:05}.png")))).collect();
    assert!(!out.join("frame_00011.png").exists(), "one frame too many");
    assert!(frames.iter().all(|f| (f.width, f.height) == (160, 120)));
    // Each frame is the recorded pose at its time, joints and base, drawn as this process
    // draws that pose; and the hip's swing shows (the same base with the hip at rest differs).
    let (params, mut sim) = load();
    let mut renderer = SimRenderer::new(&sim, 160, 120, CameraView::default()).unwrap();
    for k in [1, 2, 4, 7] {
        let (joints, base) = pose_at(&params.robot, 0.2 * k as f64);
        let expected = draw(&mut sim, &mut renderer, &joints, base);
        assert_eq!(frames[k].mean_abs_diff(&expected), 0.0, "frame {k} is not the recorded pose at {:.1} s", 0.2 * k as f64);
        let at_rest = draw(&mut sim, &mut renderer, &params.robot.default_positions(), base);
        let swing = frames[k].mean_abs_diff(&at_rest);
        assert!(swing > 0.1, "frame {k}: the hip's swing does not show (mean difference {swing:.3})");
    }
    let sheet = read_png(&out.join("contact_sheet.png"));
    assert_eq!((sheet.width, sheet.height), (4 * 80, 60), "four half-size thumbnails in a row");
    assert_eq!(sheet.pixel(0, 0), frames[0].downscaled(2).pixel(0, 0), "the sheet starts with the first frame");
}

#[test]
fn a_bag_without_joint_states_is_refused_by_name() {
    let (_tmp, run) = render_run(false, &[]);
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("no `/joint_states` messages"), "{stderr}");
}
