# bridge: hardware conventions (params/hardware.yaml) <-> canonical joints (params/robot.yaml).
bridge:
  ros__parameters:
    imu_max_age_s: 0.01         # an IMU sample older than this (vs. the motor state stamp) is stale
    command_max_age_s: 0.005    # efforts answering a state older than this are not forwarded
    base_frame_id: base         # frame of /imu/data after the mounting rotation
