# /joint_efforts: the PD stage's efforts per canonical joint (params/robot.yaml joint_order),
# N·m or N at the joint; the bridge converts them to /hw/motor_command.
std_msgs/Header header      # stamp: the /joint_states sample these efforts answer (the bridge finds its hardware tick by it)
uint64 tick                 # that sample's tick slot, round(stamp * hardware_hz)
uint8 mode                  # ControlMode constant the PD stage was in
float64[] effort
