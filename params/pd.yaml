# pd: the 1 kHz PD stage and the safety mode machine. Gains and limits are robot.yaml's.
pd:
  ros__parameters:
    startup_mode: damping       # damping | stand | walk: requested by itself startup_delay_s after the first state
    startup_delay_s: 0.0        # hardware time after the first state
    stand_ramp_s: 1.5           # stand: ramp from the measured pose to the default pose over this time
    damping_kd_scale: 1.0       # damping mode: kp = 0, kd = scale * robot.yaml kd
    state_timeout_s: 0.02       # no fresh joint state / IMU for this long -> damping
    use_sim_time: false         # true: the state timeout runs on /clock (lockstep sim: a stalled machine is not a fault)
    target_timeout_s: 0.02      # walk: no fresh joint target for this long -> damping
    input_wait_s: 0.0005        # wall time to wait for this tick's IMU sample (and, walking, the previous tick's target)
    tilt_limit_rad: 0.6         # |roll| or |pitch| beyond this: a fall -> damping
    torque_feasible_targets: false  # true: pull targets into the band where the PD torque stays within limits
    kp_scale: 1.0               # stand/walk stiffness = kp_scale * robot.yaml kp (live: ros2 param set /pd kp_scale 0.8; max 1.5)
    kd_scale: 1.0               # stand/walk damping = kd_scale * robot.yaml kd (live; max 1.5)
    policy_timeout_s: 0.0       # walking with a policy: no action for this long -> stop and stand (0: no policy expected)
    stop_timeout_s: 4.0         # a stop (stand while walking) that gait has not finished after this long stands from the measured pose
    stand_balance:              # standing, the rods act as ankles on the IMU (l04_math::balance): a foot turns by
      pitch_gain: 1.5           # u = gain * lean + rate_gain * pitch rate (rad): pd's stand alone on randomised physics
      pitch_rate_gain_s: 0.1    # 64/64 draws for 10 s (33/64 without; docs/status.md)
      roll_gain: 0.25           # roll: without it the committed policy's stops tip sideways in the stand (8/16 held in place,
                                # 3/16 on randomised physics; 16/16, 15/16 with it); at 0.5 a lost policy falls (docs/log/2026-12-22.md)
      roll_rate_gain_s: 0.0
      max_rad: 0.15             # bound on either rotation (0.15 rad: 7.5 mm of rod difference along a foot)
      min_rod_load_n: 30.0      # only with weight on the feet (rods push ~300 N standing, pull ~15 N hanging on the rig)
    catch_step:                 # standing (ramp done, weight on the feet), a push whose capture point leaves the feet
      enabled: true             # steps to catch it: CATCH (gait steps, the policy at a zero command), then the stop
      beyond_forward_m: 0.05    # capture point this far ahead/behind the feet's midpoint (the rods' half spacing)
      beyond_sideways_m: 0.12   # this far to either side (about the feet's half spacing)
      stepping_s: 0.25          # CATCH this long, then STOPPING (gait steps stop_settle_s more and stands)
