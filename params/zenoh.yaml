# Zenoh, the second middleware: used instead of DDS when RMW_IMPLEMENTATION=rmw_zenoh_cpp,
# as in ROS 2. Every node and tool opens one peer session (rmw_zenoh's layout: keys, type
# hashes, attachments and liveliness tokens), connects to the router for discovery and then
# talks to the other peers directly. Multicast scouting is always off.
# Environment, as rmw_zenoh reads it: ZENOH_SESSION_CONFIG_URI / ZENOH_ROUTER_CONFIG_URI
# (a zenoh json5 file replacing this file's section), ZENOH_CONFIG_OVERRIDE
# ('key=value;key=value', applied last), e.g. connect/endpoints=["tcp/192.168.1.10:7447"].
# A laptop watching the robot connects its session to the robot's router (docs/zenoh.md):
# give the router a listen endpoint on the robot's Wi-Fi address for that.
/**:
  ros__parameters:
    zenoh:
      session:
        connect: ["tcp/127.0.0.1:7447"]   # the router `l04 router` (the launch scripts start it)
        listen: ["tcp/127.0.0.1:0"]       # any free loopback port for the direct peer links
      router:
        listen: ["tcp/127.0.0.1:7447"]    # loopback only by default: add the Wi-Fi address to let a laptop in
        lan:                              # and name its interface here: over it only /cmd_vel in, damp/estop (and
          interfaces: []                  # stand/walk if allowed), the graph, /l04/mode, /diagnostics, /gait/state out
          allow_stand: false              # (docs/network.md); [] = no access control
          allow_walk: false
          # Mutual TLS for the door (docs/zenoh.md): listen on tls/<Wi-Fi address>:7448 instead of tcp/, and
          # only laptops with a certificate this CA signed get in (paths relative to this directory):
          # tls: {root_ca: certs/ca.pem, certificate: certs/router.pem, private_key: certs/router.key, clients: [laptop]}
