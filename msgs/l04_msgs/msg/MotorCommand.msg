# /hw/motor_command: efforts for the motor drivers, in HARDWARE conventions.
std_msgs/Header header      # stamp: the state sample this command was computed from
uint64 tick                 # the MotorState tick this command answers
float64[] effort            # per motor, hardware order and units (N·m or N at the motor)
