# Feedforward gait, low-pass filter and control rates (paper sections 3 and 4.1).
# Foot depths are in the paper frame: origin at the COM point, Z DOWN (larger = lower foot).
# z_max_m must equal the default stance's foot depth (checked by `l04 check-params`).
/**:
  ros__parameters:
    gait:
      rates:
        hardware_hz: 1000          # PD, filter and sensor tick (paper: 1000 Hz)
        policy_hz: 40              # policy and IK (paper: 40 Hz); must divide hardware_hz
      feedforward:
        period_s: 0.6              # [A] one left + one right step
        double_support_fraction: 0.4   # [A] fraction of the cycle with both feet down (0.2 fell sideways: docs/training.md)
        z_max_m: 0.835             # stance depth = com_to_o + b + default leg length (0.17 + 0.085 + 0.58)
        z_min_m: 0.785             # [A] swing apex: 5 cm foot lift
        sway_m: 0.10               # [A] lateral sway of the feet relative to the COM (each foot is 0.10 m off the midline)
        sway_lead_fraction: 0.0    # [A] the sway starts this fraction of the cycle before the lift (<= double_support_fraction / 2)
        x_m: 0.0                   # forward offset of both feet
        first_swing: from_command  # left | right | random | from_command
        apply_prior: true          # false: the phase runs, the feet stay at the stance (training's no-prior baseline)
        stride_gain: 1.0           # share of the command's kinematic stride added to the feet's x (0 = the paper's
                                   # prior, z and y only: 2 M steps of training did not find the forward step, docs/training.md);
                                   # added by gait for each policy action's command (l04_math::FeedforwardParams::stride_at)
        turn_gain: 0.0             # the hip-yaw ratchet (FeedforwardParams::turn_at, TurnLatch) is off: the policy
                                   # steers the hip yaw itself, as the paper learns it end to end (the ratchet in
                                   # training from the first iteration got cancelled by the policy: docs/log/2026-12-18.md)
        turn_max_rad: 0.0
        turn_fade_mps: 0.0
        turn_settle_steps: 0
      filter:
        kind: first_order          # first_order (exact discretisation) | butterworth2
        cutoff_hz: 4.0             # paper: 4 Hz; sample period is 1/hardware_hz
