# /hw/motor_state: what the motor drivers measure, in HARDWARE conventions (motor order,
# signs, zero offsets and units as declared in params/hardware.yaml), one sample per tick.
std_msgs/Header header      # stamp: when the drivers sampled
uint64 tick                 # hardware tick counter (1 kHz); lockstep commands answer it
float64[] position          # per motor, hardware order and units (rad or m at the motor)
float64[] velocity
float64[] effort            # measured effort (N·m or N at the motor)
