# /joint_efforts: the PD stage's efforts per canonical joint (params/robot.yaml joint_order),
# N·m or N at the joint; the bridge converts them to /hw/motor_command.
std_msgs/Header header      # stamp: the /joint_states sample these efforts answer (the bridge finds its hardware tick by it)
uint64 tick                 # that sample's tick slot, round(stamp * hardware_hz)
uint8 mode                  # ControlMode constant the PD stage was in
float64[] effort
# Drivers that close the PD loop themselves (params/hardware.yaml driver_pd): the setpoint
# they track, per canonical joint; empty when the drivers take efforts only. The driver then
# applies effort + kp * (position - q) - kd * qdot on its own reading, so `effort` is the
# feed-forward part (0 from the suite's PD stage).
float64[] position          # target (rad or m)
float64[] kp                # N·m/rad or N/m
float64[] kd                # N·m·s/rad or N·s/m
