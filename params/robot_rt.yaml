# Real-time settings of the 1 kHz loops on the robot's onboard computer, layered over the
# nodes' own files by launch_scripts/robot.sh --rt and the systemd units:
#   bridge --ros-args --params-file params/bridge.yaml --params-file params/robot_rt.yaml
# Each loop sets them on its main thread before its DDS context starts, so the DDS threads
# that hand the 1 kHz messages over inherit them. Refused (no CAP_SYS_NICE, RLIMIT_RTPRIO 0,
# RLIMIT_MEMLOCK too small): a warning and a normal-priority loop, never a crash.
# The torque path (bridge, pd; the composed chain takes pd's block) above the filter (gait);
# the policy (40 Hz) and tools stay at normal priority. Kernel threads for the NIC and the
# motor bus IRQs usually run at 50: stay above them.
# [A] cpus: leave empty until the board's core count and IRQ affinity are known; then pin
# the 1 kHz nodes to one isolated core (isolcpus= / nohz_full= on the kernel command line).
bridge:
  ros__parameters:
    realtime: {fifo_priority: 80, cpus: [], lock_memory: true, prefault_stack_kib: 256}
gait:
  ros__parameters:
    realtime: {fifo_priority: 70, cpus: [], lock_memory: true, prefault_stack_kib: 256}
pd:
  ros__parameters:
    realtime: {fifo_priority: 80, cpus: [], lock_memory: true, prefault_stack_kib: 256}
