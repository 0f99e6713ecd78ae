# /joint_targets: filtered joint position targets for the PD stage, 1 kHz,
# canonical joint order (params/robot.yaml joint_order), rad or m.
std_msgs/Header header      # stamp: the hardware tick's stamp
uint64 tick                 # hardware tick this target is for
float64[] position
