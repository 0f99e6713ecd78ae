# /joint_targets: filtered joint position targets for the PD stage, 1 kHz,
# canonical joint order (params/robot.yaml joint_order), rad or m.
std_msgs/Header header      # stamp: the /joint_states sample this target was computed at
uint64 tick                 # that sample's tick slot, round(stamp * hardware_hz); pd applies it on the next tick
float64[] position
