# /l04/mode (latched: reliable, transient local): the PD stage's safety mode.
uint8 DAMPING=0             # kp = 0, kd > 0: the safe state, and where every fault lands
uint8 STAND=1               # ramp from the measured pose to the default pose, then hold it
uint8 WALK=2                # follow /joint_targets from the gait node
uint8 ESTOP=3               # damping, latched until /l04/damp acknowledges it
uint8 STOPPING=4            # walking on while the command winds down and gait stands at double support, then STAND
uint8 CATCH=5               # pushed while standing: stepping at a zero command to catch it, then STOPPING

std_msgs/Header header      # stamp: the tick the mode began
uint64 tick                 # tick slot the mode began, round(stamp * hardware_hz)
uint8 mode
string reason               # why the mode changed (service call, watchdog, fall, ...)
