# /policy/action: the policy's residual foot placement (paper frame, after scale and clip),
# added by gait to the feedforward of the tick it answers, with the prior's command terms
# (stride, ratchet) for `command`.
std_msgs/Header header      # stamp: when inference finished
uint64 gait_tick            # the GaitState tick this action answers
float64[6] action           # x_l, x_r, y, z_l, z_r (m), yaw (rad)
float64[3] command          # the velocity command the observation held: the smoothed /cmd_vel, vx, vy (m/s), wz (rad/s)
