# /gait/state: the feedforward prior at the policy rate (40 Hz), for the policy to observe.
# Foot placements are in the paper frame: origin at the COM point, x forward, y left, z DOWN.
uint8 STANDING=0
uint8 STEPPING=1
uint8 STOPPING=2

std_msgs/Header header      # stamp: the /joint_states sample of this policy step
uint64 tick                 # tick slot of this policy step, round(stamp * hardware_hz)
uint8 mode                  # STANDING | STEPPING | STOPPING
float64 phase               # gait cycle phase in [0, 1)
float64[6] feedforward      # x_l, x_r, y, z_l, z_r (m), yaw (rad)
float64[] feedforward_joints  # IK of the feedforward, lower-body joints in canonical order
float64[6] residual         # the policy residual applied since the previous policy step (zeros: none)
uint64 residual_tick        # the policy step that residual answers (0 with no residual)
