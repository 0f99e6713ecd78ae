//! MuJoCo-backed checks of the model and the math (one process for all slow sim tests).

use l04_math::{SeededRng, Side, TargetClamp};
use l04_sim::{L04Sim, MUJOCO_VERSION};
use l04_tests::{model_path, params};

fn sim() -> (l04_params::Params, L04Sim) {
    let p = params();
    let sim = L04Sim::load(&model_path(), &p.robot).unwrap_or_else(|e| panic!("{e}"));
    (p, sim)
}

#[test]
fn the_model_loads_in_the_pinned_mujoco_with_params_effort_limits() {
    assert_eq!(L04Sim::mujoco_version(), MUJOCO_VERSION);
    let (p, sim) = sim();
    let ranges = sim.model().actuator_ctrlrange();
    for (joint, range) in p.robot.joints().iter().zip(ranges) {
        assert_eq!(*range, [-joint.effort_max, joint.effort_max], "{}", joint.name);
    }
}

#[test]
fn ik_agrees_with_mujoco_kinematics() {
    let (p, mut sim) = sim();
    let model = p.robot.leg_model();
    let mut canonical = p.robot.default_positions();
    let mut rng = SeededRng::new(0x5eed);
    let mut worst = 0.0f64;
    sim.set_base_pose([0.3, -0.2, 1.5], [1.0, 0.0, 0.0, 0.0]);
    for k in 0..3000 {
        // Targets: FK of random in-workspace poses, so every one is reachable.
        let target = model.forward_placement(&model.sample_flat_foot_joints(&mut rng, 1e-4));
        let ik = model.inverse(&target).unwrap();
        assert!(!ik.clamped.any());
        p.robot.lower_into_canonical(&ik.joints, &mut canonical);
        if k % 2 == 1 {
            // A tilted base must not matter: sites are compared in the base frame.
            let (s, c) = (0.3f64).sin_cos();
            sim.set_base_pose([0.0, 0.0, 1.0], [c, s * 0.6, s * 0.8, 0.0]);
        }
        sim.set_joint_positions(&canonical);
        sim.kinematics();
        let legs = model.forward(&ik.joints);
        for side in Side::BOTH {
            let ours = legs[side].foot_m;
            let site = sim.foot_site_paper(side);
            let tips = sim.rod_tip_midpoint_paper(side);
            for i in 0..3 {
                worst = worst.max((ours[i] - site[i]).abs()).max((ours[i] - tips[i]).abs());
            }
            // The IK's own target, through MuJoCo: x and z per foot.
            assert!((site[0] - target.x_m[side]).abs() < 1e-6 && (site[2] - target.z_m[side]).abs() < 1e-6);
        }
        let mean_y = 0.5 * (sim.foot_site_paper(Side::Left)[1] + sim.foot_site_paper(Side::Right)[1]);
        assert!((mean_y - target.y_m).abs() < 1e-6);
    }
    println!("IK/FK vs MuJoCo over 3000 poses: worst {worst:e} m");
    assert!(worst < 1e-6, "IK/FK vs MuJoCo sites and rod tips: {worst} m");
}

#[test]
fn pd_at_the_default_pose_stands_for_10_s() {
    let (p, mut sim) = sim();
    let pd = p.robot.joint_pd(TargetClamp::PositionOnly);
    let target = p.robot.default_positions();
    sim.kinematics();
    let nominal_height = sim.base_position()[2];
    let steps = (10.0 / sim.timestep_s()).round() as usize;
    let (mut worst_height, mut worst_tilt, mut worst_pair) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..steps {
        sim.step_pd(&pd, &target).unwrap();
        if k > 500 {
            // After the first 0.5 s of settling onto the contacts.
            worst_pair = worst_pair.max(sim.split_pair_mismatch());
        }
        let (roll, pitch) = sim.base_roll_pitch();
        worst_tilt = worst_tilt.max(roll.abs()).max(pitch.abs());
        worst_height = worst_height.max((sim.base_position()[2] - nominal_height).abs());
    }
    let [x, y, _] = sim.base_position();
    println!(
        "standing 10 s: |Δh| max {:.4} m, tilt max {:.3}°, split-pair max {:.2e} rad, drift ({x:.4}, {y:.4}) m",
        worst_height,
        worst_tilt.to_degrees(),
        worst_pair
    );
    assert!(worst_height < 0.02, "base height moved {worst_height} m");
    assert!(worst_tilt.to_degrees() < 3.0, "tilted {}°", worst_tilt.to_degrees());
    assert!(worst_pair < 1e-3, "split pair differs by {worst_pair} rad");
    assert!(x.hypot(y) < 0.05, "slid away: ({x}, {y})");
}

#[test]
fn the_imu_reads_free_fall_then_gravity_once_standing() {
    let (p, mut sim) = sim();
    let pd = p.robot.joint_pd(TargetClamp::PositionOnly);
    let target = p.robot.default_positions();
    let n = pd.len();
    // The keyframe puts the tips exactly on the floor: the first step is (nearly) free fall,
    // which an accelerometer reads as ~0 specific force.
    sim.step(&vec![0.0; n]).unwrap();
    assert!(sim.imu().accel_mps2.iter().all(|a| a.abs() < 0.5), "{:?}", sim.imu().accel_mps2);
    for _ in 0..2000 {
        sim.step_pd(&pd, &target).unwrap();
    }
    let imu = sim.imu();
    let g = imu.accel_mps2;
    let norm = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    assert!((norm - 9.81).abs() < 0.05 && g[2] > 9.7, "standing still: {g:?}");
    assert!(imu.gyro_radps.iter().all(|w| w.abs() < 0.05), "{:?}", imu.gyro_radps);
    assert!(imu.quat_wxyz[0] > 0.999, "upright: {:?}", imu.quat_wxyz);
}

#[test]
fn non_finite_efforts_are_refused_before_stepping() {
    let (_, mut sim) = sim();
    let mut tau = vec![0.0; 16];
    tau[3] = f64::NAN;
    let t0 = sim.time_s();
    assert!(matches!(sim.step(&tau), Err(l04_sim::SimError::NonFinite { index: 3, .. })));
    assert_eq!(sim.time_s(), t0, "no step was taken");
    assert!(sim.step(&[0.0; 3]).is_err());
    let pd = l04_params::Params::load(&l04_tests::params_dir()).unwrap().robot.joint_pd(TargetClamp::PositionOnly);
    assert!(matches!(sim.step_pd(&pd, &[0.0; 8]), Err(l04_sim::SimError::Pd(_))), "lower body only: refused, no panic");
    assert_eq!(sim.time_s(), t0);
}

#[test]
fn physics_variations_change_masses_com_and_friction_and_the_identity_restores_the_model() {
    use l04_sim::PhysicsVariation;
    let (p, mut sim) = sim();
    let total = sim.model().body_subtreemass()[0];
    let masses = sim.model().body_mass().to_vec();
    let ipos = sim.model().body_ipos().to_vec();

    let heavier = PhysicsVariation { mass_scale: vec![1.2; sim.body_count()], base_com_offset_m: [0.02, 0.0, -0.01], ..Default::default() };
    sim.set_physics(&heavier).unwrap();
    // set_const ran: the derived subtree mass follows the new masses.
    assert!((sim.model().body_subtreemass()[0] - 1.2 * total).abs() < 1e-9 * total);
    // Exactly one body's COM moved, by the offset.
    let moved: Vec<[f64; 3]> = sim.model().body_ipos().iter().zip(&ipos).filter(|(a, b)| a != b).map(|(a, b)| std::array::from_fn(|k| a[k] - b[k])).collect();
    assert_eq!(moved.len(), 1);
    assert!((moved[0][0] - 0.02).abs() < 1e-12 && (moved[0][2] + 0.01).abs() < 1e-12, "{moved:?}");
    // A variation applies to the loaded model, never on top of the previous one.
    sim.set_physics(&heavier).unwrap();
    assert!((sim.model().body_subtreemass()[0] - 1.2 * total).abs() < 1e-9 * total);
    sim.set_physics(&PhysicsVariation::default()).unwrap();
    assert_eq!(sim.model().body_mass(), &masses[..]);
    assert_eq!(sim.model().body_ipos(), &ipos[..]);

    // Friction: every geom's sliding coefficient scaled (MuJoCo takes a contact pair's larger
    // one), torsional and rolling left alone.
    let friction = sim.model().geom_friction().to_vec();
    sim.set_physics(&PhysicsVariation { friction_scale: 0.5, ..Default::default() }).unwrap();
    for (now, before) in sim.model().geom_friction().iter().zip(&friction) {
        assert_eq!(*now, [0.5 * before[0], before[1], before[2]]);
    }
    // And the simulation runs on the varied model (it stands, as on the nominal one).
    let pd = p.robot.joint_pd(TargetClamp::PositionOnly);
    let target = p.robot.default_positions();
    sim.reset_to_stand();
    for _ in 0..1000 {
        sim.step_pd(&pd, &target).unwrap();
    }
    assert!(sim.base_position()[2] > 0.8, "fell at half friction: {:?}", sim.base_position());
    sim.set_physics(&PhysicsVariation::default()).unwrap();
    assert_eq!(sim.model().geom_friction(), &friction[..]);

    for bad in [
        PhysicsVariation { friction_scale: f64::NAN, ..Default::default() },
        PhysicsVariation { mass_scale: vec![1.0, -1.0], ..Default::default() },
        PhysicsVariation { base_com_offset_m: [f64::INFINITY, 0.0, 0.0], ..Default::default() },
    ] {
        assert!(matches!(sim.set_physics(&bad), Err(l04_sim::SimError::Physics(_))), "{bad:?}");
    }
}
