# gait node: its own settings. The gait itself (feedforward shape, filter, rates) is the
# robot-wide params/gait.yaml, which the policy and the trainer read too.
gait:
  ros__parameters:
    seed: 0                     # draws for first_swing: random
    walk_start_delay_ticks: 25  # stepping starts this many ticks after pd enters walk, on a policy-step boundary
    expect_policy: false        # true (a policy node runs): wait for each policy step's action at the next tick
    action_wait_s: 0.0009       # how long to wait for it (wall time; lockstep sims use more)
    stop_settle_s: 1.5          # a stop (a stand while walking) steps on this long while the command winds down, then
                                # the feet come down at double support (at once when no policy answers)
    fallback_stride_scale: 2.0  # no policy answering: the prior's stride at this multiple of the speed it last tracked
                                # (policy killed at 0.3 m/s: 0/16 stops held at 0 or 1, 11/16 at 2, 1/16 at 3; docs/log)
    fallback_fade_steps: 4      # and its last correction of the feet's x fades out over this many steps (0: dropped at
                                # once; killed stepping in place 14/16 stops held, 16/16 at 4; docs/log/2026-12-19.md)
    standby: true               # with expect_policy: gait runs its own copy of the policy every step and applies its
                                # action when the policy node does not answer (a policy killed mid-walk stops as a stand)
    standby_model_file: ""      # the standby's model: empty for policy.yaml's model_file
