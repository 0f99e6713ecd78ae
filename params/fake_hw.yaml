# fake_hw: the L04 in MuJoCo standing in for the robot's motor drivers and IMU.
# It publishes /hw/imu and /hw/motor_state in the conventions of params/hardware.yaml,
# applies /hw/motor_command, and publishes /clock and the ground truth /sim/odom, /sim/feet.
fake_hw:
  ros__parameters:
    model_file: models/l04.xml      # relative to the working directory (the launch scripts cd to the install root)
    pacing: lockstep                # lockstep: tick k+1 only after the command for tick k | realtime: 1 kHz wall clock
    lockstep_timeout_s: 0.1         # wall time to wait for a command before stepping anyway (a missed deadline)
    driver_watchdog_s: 0.02         # sim time without a valid command after which the drivers damp
    driver_damping_scale: 1.0       # driver damping kd = scale * robot.yaml kd of each joint
    fixed_base: false               # true: the base hangs pinned in the air (bring-up rig)
    fixed_base_lift_m: 0.15         # how far above the standing height it hangs
    seed: 0                         # initial-pose noise and IMU noise
    duration_s: 0.0                 # sim seconds to run, 0 = until stopped
    initial_joints: {}              # joint name -> position overriding the default stance
    initial_joint_noise: 0.0        # uniform +/- noise on every initial joint position (rad or m)
    imu_gyro_noise_radps: 0.0       # uniform +/- noise on the gyro
    ground_truth_decimation: 10     # /sim/odom and /sim/feet every N ticks
    pushes: []                      # [{time_s: 5.0, duration_s: 0.1, force_n: [0.0, 60.0, 0.0]}], world frame
    actuation_latency_ticks: 0      # ticks from accepting a command to applying it (the trainer randomises 0-20)
    motor_strength: 1.0             # every applied effort scaled by this
    imu_gyro_bias_radps: [0.0, 0.0, 0.0]   # constant gyro bias, IMU frame
    fault_nan_imu_at_s: -1.0        # fault injection for tests: from this sim time on the IMU reads NaN (<0: never)
