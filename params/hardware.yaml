# L04 hardware conventions: what the motor drivers and the IMU report, and how the bridge
# maps them to the canonical joints of params/robot.yaml. fake_hw reports in exactly these
# conventions, so the bridge is exercised in simulation as on the robot.
#
# Motor space: position p = sign * gear * q + zero_offset, velocity v = sign * gear * qdot,
# effort tau_motor = tau_joint / (sign * gear). Motor units are rad, rad/s and N·m for every
# motor (a rod's ball screw turns `gear` rad per metre). Listed in BUS order, which is
# deliberately not the canonical order.
#
# [A] = ASSUMPTION: the real bus order, gear ratios and encoder offsets come from the L04's
# driver configuration and replace these values at bring-up.
/**:
  ros__parameters:
    hardware:
      # [A] true: the drivers close the PD loop themselves (position + kp/kd setpoints at their
      # own rate, the common actuator interface): the bus delay then delays the setpoint, not
      # the feedback, and the stiff rod gains stay stable with 10 ms and more of it
      # (docs/training.md, "Randomisation, delay and the PD gains"). false: efforts only, pd's
      # law on the host (stable to 2 ms). A policy is trained for one of the two (its contract
      # says which): the committed one for true.
      driver_pd: true
      motors:                     # [A] bus order
        - {name: m00_right_rod_back,   joint: rod_back_r,  sign: -1, gear: 628.3185307179586, zero_offset: 1.5}
        - {name: m01_right_rod_front,  joint: rod_front_r, sign: -1, gear: 628.3185307179586, zero_offset: -0.7}
        - {name: m02_right_hip_pitch,  joint: hip_pitch_r, sign: -1, gear: 9.0, zero_offset: 0.25}
        - {name: m03_left_rod_back,    joint: rod_back_l,  sign: 1,  gear: 628.3185307179586, zero_offset: 2.1}
        - {name: m04_left_rod_front,   joint: rod_front_l, sign: 1,  gear: 628.3185307179586, zero_offset: -1.2}
        - {name: m05_left_hip_pitch,   joint: hip_pitch_l, sign: 1,  gear: 9.0, zero_offset: -0.4}
        - {name: m06_hip_roll,         joint: hip_roll,    sign: -1, gear: 12.0, zero_offset: 0.05}
        - {name: m07_hip_yaw,          joint: hip_yaw,     sign: 1,  gear: 6.0, zero_offset: 3.0}
        - {name: m08_head_pitch,       joint: head_pitch,  sign: -1, gear: 1.0, zero_offset: 0.0}
        - {name: m09_head_yaw,         joint: head_yaw,    sign: 1,  gear: 1.0, zero_offset: 0.1}
        - {name: m10_right_elbow,      joint: elbow_r,     sign: -1, gear: 6.0, zero_offset: 0.0}
        - {name: m11_right_shoulder_roll,  joint: shoulder_roll_r,  sign: -1, gear: 6.0, zero_offset: 0.2}
        - {name: m12_right_shoulder_pitch, joint: shoulder_pitch_r, sign: -1, gear: 6.0, zero_offset: -0.2}
        - {name: m13_left_elbow,       joint: elbow_l,     sign: 1,  gear: 6.0, zero_offset: 0.0}
        - {name: m14_left_shoulder_roll,   joint: shoulder_roll_l,  sign: 1, gear: 6.0, zero_offset: 0.2}
        - {name: m15_left_shoulder_pitch,  joint: shoulder_pitch_l, sign: 1, gear: 6.0, zero_offset: -0.2}
      imu:
        frame_id: imu_link
        # [A] mounting of the IMU on the base, roll-pitch-yaw (deg, FLU, fixed axes): mounted
        # upside down and turned a quarter turn, so a level robot's raw IMU reads -9.81 on z.
        mount_rpy_deg: [180.0, 0.0, 90.0]
