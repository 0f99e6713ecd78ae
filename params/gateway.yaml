# gateway: the robot's one door to the network (docs/network.md). The suite itself runs
# loopback-only; a laptop reaches the robot through this node, on its own domain.
gateway:
  ros__parameters:
    remote_domain_id: 42          # the laptop's ROS_DOMAIN_ID (must differ from the robot's)
    remote_interfaces: []         # [A] IPv4 of the robot's Wi-Fi or Ethernet interface, e.g. [192.168.1.20] (one); []: all
    cmd_vel_max: [0.3, 0.2, 0.5]  # remote |vx| m/s, |vy| m/s, |wz| rad/s (policy.yaml's limits apply on top)
    allow_stand: true             # /l04/damp and /l04/estop are always served
    allow_walk: true
    service_timeout_s: 2.0        # pd must answer a forwarded call within this time
    telemetry_hz: 50.0            # /joint_states and /imu/data on the network side
