# The policy: observation and action layout (the trainer's, carried by the exported model as
# metadata and checked at load), velocity-command limits, and the node's timing.
# Term conventions (frames, units, order): crates/l04_math/src/observation.rs and docs/conventions.md.
policy:
  ros__parameters:
    model_file: models/policy.onnx   # the default policy (trained in the training issue)
    sensor_max_age_s: 0.01           # joint state / IMU older than this at a policy step: publish nothing
    input_wait_s: 0.0005             # wall time to wait for the policy step's own joint state and IMU sample
    late_after_s: 0.001              # an inference step taking longer than this counts as late (/diagnostics)
    observation:                     # in order; scale/offset: a number, a list (one per element) or `default` (the default stance)
      - {term: feedforward_joints,    scale: 1.0,  offset: default, clip: 100.0, history: 1}
      - {term: base_roll_pitch,       scale: 1.0,  offset: 0.0,     clip: 100.0, history: 1}
      - {term: base_angular_velocity, scale: 0.25, offset: 0.0,     clip: 100.0, history: 1}
      - {term: joint_positions,       scale: 1.0,  offset: default, clip: 100.0, history: 1}
      - {term: joint_velocities,      scale: 0.05, offset: 0.0,     clip: 100.0, history: 1}
      - {term: phase,                 scale: 1.0,  offset: 0.0,     clip: 100.0, history: 1}
      - {term: last_action,           scale: 1.0,  offset: 0.0,     clip: 100.0, history: 1}
      - {term: command,               scale: [2.0, 2.0, 0.25], offset: 0.0, clip: 100.0, history: 1}
    action:                          # residual = clip(scale * network output, +-clip), paper frame
      scale: [0.05, 0.05, 0.03, 0.03, 0.03, 0.1]   # [A] x_l, x_r (m), y (m), z_l, z_r (m), yaw (rad)
      clip:  [0.10, 0.10, 0.05, 0.04, 0.04, 0.3]   # [A]
    cmd_vel:
      min: [-0.3, -0.2, -0.6]        # [A] vx m/s, vy m/s, wz rad/s: the most negative command taken, and
      max: [0.5, 0.2, 0.6]           # [A] the largest: train.yaml's command ranges (beyond them the policy was never
                                     # trained; the old model, clamped to 0.6 m/s, fell)
      max_accel: [1.0, 1.0, 2.0]     # [A] per second; the command ramps to the target at this rate
      timeout_s: 0.0                 # 0: off (ros2 topic pub repeats at 1 Hz); > 0 zeroes an unrenewed command
