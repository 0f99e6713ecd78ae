# /hw/motor_command: efforts for the motor drivers, in HARDWARE conventions.
std_msgs/Header header      # stamp: the state sample this command was computed from
uint64 tick                 # the MotorState tick this command answers
float64[] effort            # per motor, hardware order and units (N·m or N at the motor)
# Drivers with their own PD loop (params/hardware.yaml driver_pd): the setpoint per motor,
# in motor units (kp in N·m/rad of the motor = joint kp / gear²); empty: effort only. The
# driver applies effort + kp * (position - p) - kd * v on each of its own readings.
float64[] position
float64[] kp
float64[] kd
