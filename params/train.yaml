# PFRL training (crates/l04_train, `l04 train --config params/train.yaml`). The robot, gait,
# observation and action are params/'s other files: the trainer runs the deployment code.
l04_train:
  ros__parameters:
    seed: 1
    iterations: 400
    envs: 32                      # split over the threads, one MuJoCo MjData each
    threads: 2
    steps_per_env: 32             # policy steps per env per iteration (0.8 s at 40 Hz)
    episode_s: 20.0
    commands:
      vx_mps: [-0.2, 0.5]
      vy_mps: [-0.1, 0.1]
      wz_radps: [-0.6, 0.6]
      resample_s: 5.0
      zero_fraction: 0.2          # this share of commands is zero (stepping in place)
    network:
      hidden: [128, 128]
      elu_alpha: 1.0
      init_log_std: -1.0          # exploration noise on the raw action (policy.yaml scales it)
    ppo:
      gamma: 0.99
      lambda: 0.95
      clip: 0.2
      epochs: 4
      minibatches: 2
      learning_rate: 0.0003
      desired_kl: 0.01
      entropy: 0.002
      value: 1.0
    rewards:                      # weight * exp(-error^2 / sigma), the paper's three rewards
      linear_velocity: {weight: 1.0, sigma: 0.05}   # (m/s)^2
      yaw_rate: {weight: 0.5, sigma: 0.1}           # (rad/s)^2
      stability: {weight: 0.5, sigma: 0.02}         # rad^2, roll^2 + pitch^2
      leg_length: {weight: 0.5, sigma: 0.0004}      # m^2, both legs, and zero outside robot.yaml's range
    smoothness:                   # the paper's smooth regularisation (section 4.3)
      temporal: 0.01
      spatial: 0.01
      three_policy: 0.01
      value: 0.01
      epsilon: 0.1                # L2 ball radius in normalised observation units
      samples: 2
    randomization:                # per episode, through fake_hw's driver model (friction, masses: not yet)
      actuation_latency_ticks: [0, 20]   # 0-20 ms from command to torque
      motor_strength: [0.9, 1.1]
      imu_gyro_noise_radps: 0.02
      imu_gyro_bias_radps: 0.02
      initial_joint_noise: 0.01
      push_probability: 0.5
      push_force_n: 40.0
      push_duration_s: 0.1
