# PFRL training (crates/l04_train, `l04 train --config params/train.yaml`). The robot, gait,
# observation and action are params/'s other files: the trainer runs the deployment code.
l04_train:
  ros__parameters:
    seed: 1
    iterations: 3900              # the last; host_run below trains the first part with pd's loop on the host
    envs: 128                     # split over the threads, one MuJoCo MjData each (4096 samples per iteration:
                                  # at 1024 the gradient was too noisy to learn balance in 200 k steps)
    threads: 2
    steps_per_env: 32             # policy steps per env per iteration (0.8 s at 40 Hz)
    episode_s: 20.0
    stagger_episodes: true        # each env's first episode of a run (fresh or resumed) ends after a uniform share of episode_s:
                                  # resumed without it, all envs of a learner that rarely falls started, resampled and timed out
                                  # in step, and every continuation lost speed (docs/log/2026-12-23.md, session 15; the shipped
                                  # lineage has it from 3600 on)
    commands:
      vx_mps: [-0.3, 0.5]
      vy_mps: [-0.2, 0.2]
      wz_radps: [-0.6, 0.6]         # policy.yaml's cmd_vel.max clamps what a user asks to the trained range
      axis_probability: [0.6, 0.25, 0.5]   # each axis asked independently: sideways-only and in-place turns are common
      resample_s: 5.0
      zero_fraction: 0.15         # and zero when no axis is drawn: ~26 % of commands are zero (stepping in place;
                                  # zero commands alone first taught a policy to cancel the stride: docs/training.md)
      far_change_probability: 0.0 # of the resamples, large changes (a start to full speed, a reversal): the stages
    network:
      hidden: [128, 128]
      elu_alpha: 1.0
      init_log_std: -1.0          # exploration noise on the raw action (policy.yaml scales it)
      output_gain: 0.01           # the first policy is ~ a zero residual: the prior alone
    ppo:
      gamma: 0.99
      lambda: 0.98
      clip: 0.2
      epochs: 5
      minibatches: 4
      learning_rate: 0.001
      desired_kl: 0.03            # at 0.01 the mean moved too little per iteration: balance took > 1 M steps
      entropy: 0.002
      value: 1.0
      reward_scale: 0.01          # 1 - gamma: returns of order 1 (at 1.0 the critic lagged: value loss ~100)
      symmetry: 0.0               # ‖π(mirrored s) − mirrored π(s)‖² (l04_math::mirror), on from a stage below: from the start
                                  # (0.5, runs p5, p6) no drift, but slower forward, weak turns and +0.5 m/s falls (docs/log/2026-12-18.md)
    rewards:                      # weight * exp(-error^2 / sigma), the paper's three rewards
      linear_velocity: {weight: 1.0, sigma: 0.05}   # (m/s)^2, narrowed by the stages below (from 0.02 a policy that
                                                    # stood still at 0.3 m/s asked earned ~nothing to move: it never walked)
      yaw_rate: {weight: 1.0, sigma: 0.1}           # (rad/s)^2; narrowed by the stages below
      stability: {weight: 0.5, sigma: 0.02}         # rad^2, roll^2 + pitch^2
      leg_length: {weight: 0.5, sigma: 0.0004}      # m^2, both legs' commanded length, and zero outside robot.yaml's range
      velocity_average_s: 0.6     # track the base velocity averaged over one gait cycle: instantaneous, the sway's
                                  # swing (0.11 m/s rms error) hid a 0.02 m/s forward drift at zero command
      yaw_average_s: 0.6          # the yaw rate's window (one cycle: blind to the in-step yaw swing, docs/training.md)
    smoothness:                   # the paper's smooth regularisation (section 4.3)
      temporal: 0.01
      spatial: 0.01
      three_policy: 0.01
      value: 0.01
      epsilon: 0.1                # L2 ball radius in normalised observation units
      search_steps: 3             # projected gradient ascent for the worst case in the ball (paper 4.3)
      batch_fraction: 0.25        # the smooth terms on a quarter of each minibatch: on all of it they took 5x the PPO
                                  # update's time (2.4 s vs 0.4 s per iteration)
    randomization:                # per episode: the simulator's physics and fake_hw's driver model
      curriculum_iterations: [300, 800]  # nominal until the first, full ranges from the second
      friction: [0.5, 1.25]
      link_mass: [0.9, 1.1]       # each body's mass and inertia, independently
      base_com_offset_m: 0.02     # ± per axis
      actuation_latency_ticks: [0, 10]   # ms from command to the drivers: with their PD loop (hardware.yaml driver_pd) the
                                         # delay holds the setpoint back, not the feedback (rig: rods 3.4 mm rms at 10 ms);
                                         # pd's loop on the host is stable to 2 ms only (train_policy.sh's first run)
      motor_strength: [0.9, 1.1]
      imu_gyro_noise_radps: 0.02
      imu_gyro_bias_radps: 0.02
      initial_joint_noise: 0.01
      push_probability: 0.5
      push_force_n: 40.0          # the benchmark pushes with 60 N; trained at 60 the policy stood rather than walked (docs/log)
      push_duration_s: 0.1
    host_run:                     # launch_scripts/train_policy.sh's first run (`l04-train --host-run`, hardware.yaml driver_pd false)
      iterations: 1200
      actuation_latency_ticks: [0, 2]   # robot.yaml's gains are stable to 2 ms with pd's loop on the host
      critic_warmup: 20              # the second run's fresh critic trains alone first
    stages:                       # the recipe's later stages: from an iteration on these replace the values above
      # The narrow kernels are flat at a 0.25 m/s miss: a second, wide scale keeps a gradient towards a backward gait
      # (the kernel averages the two, so twice the weight keeps the narrow slope).
      - {from_iteration: 600, linear_sigma: 0.02, yaw_sigma: 0.05, linear_coarse_sigma: 0.05, linear_weight: 2.0}
      - {from_iteration: 900, linear_sigma: 0.01, yaw_sigma: 0.03}
      # In the drivers' loop (from 1200): from 1500 a third of the resamples are large command changes
      # (without them the policy fell after every start to 0.5 m/s and every reversal: steering benchmark),
      # and smaller steps (the exports of one run swing less).
      - {from_iteration: 1500, desired_kl: 0.01, far_change_probability: 0.3}
      # Late, the mirror loss takes out the sideways drift and, over 600 iterations, the weak one-sided turns (in place from
      # ~50 % of the asked rate to ~90 %); the yaw kernel's wide scale at twice the weight adds the walking left turn and
      # costs some heading steadiness and backward speed (runs cs1sym, ys1 and its ablation abl1: docs/log/2026-12-22.md).
      - {from_iteration: 2100, symmetry: 0.1}
      - {from_iteration: 2400, yaw_coarse_sigma: 0.1, yaw_weight: 2.0}
      - {from_iteration: 3000, yaw_weight: 1.5}
      # 3300-3600 with these settings steadied the heading walking straight (1 s yaw-rate std 0.06-0.09 -> 0.03-0.07); the
      # yaw kernel's narrow scale at 0.01 from 3300 did no better (runs ctl, ysig: docs/log/2026-12-23.md).
      # 3600-3900 with 50 N training pushes and staggered episodes: export 3850 (shipped) met the 0.5 m/s heading, both
      # walking turns and every randomised command (≥ 97 %); walking pushes unchanged (run pstag: docs/log/2026-12-23.md).
      - {from_iteration: 3600, push_force_n: 50.0}
