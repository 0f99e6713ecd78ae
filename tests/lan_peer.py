"""A standard ROS 2 node (rclpy, Fast DDS) on the laptop's side of tests/lan.rs, with the
robot as its static peer: DOMAIN is the robot's own (it must see nothing) or the gateway's
network side (it must see the gateway's set, send a too-fast /cmd_vel and e-stop through
it). Prints one JSON object.

    lan_peer.py DOMAIN look|estop
"""
import json
import os
import sys
import time

domain, action = sys.argv[1], sys.argv[2]
os.environ["ROS_DOMAIN_ID"] = domain
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
os.environ["ROS_STATIC_PEERS"] = "10.99.0.1"

import rclpy  # noqa: E402  (after the environment it reads)
from rclpy.node import Node  # noqa: E402


def main():
    rclpy.init()
    node = Node("laptop")
    report = {}
    seen_gateway = False
    deadline = time.monotonic() + (20.0 if action == "estop" else 8.0)
    while time.monotonic() < deadline and not seen_gateway:
        rclpy.spin_once(node, timeout_sec=0.1)
        seen_gateway = action == "estop" and "/l04/estop" in dict(node.get_service_names_and_types())
    if action == "estop":
        time.sleep(1.0)  # the rest of the graph, as a user's `ros2 topic list` would see it
        for _ in range(20):
            rclpy.spin_once(node, timeout_sec=0.05)
    report["nodes"] = sorted(name for name, _ns in node.get_node_names_and_namespaces() if name != "laptop")
    report["topics"] = sorted(name for name, _types in node.get_topic_names_and_types() if name not in ("/rosout", "/parameter_events"))
    report["services"] = sorted(name for name, _types in node.get_service_names_and_types() if not name.startswith("/laptop/"))
    if action == "estop":
        from geometry_msgs.msg import Twist
        from ros2_common import call_trigger  # tests/, this script's directory

        # Too fast on every axis: the gateway forwards it clamped (the robot side records it).
        publisher = node.create_publisher(Twist, "/cmd_vel", 10)
        fast = Twist()
        fast.linear.x, fast.linear.y, fast.angular.z = 1.0, -1.0, -2.0
        for _ in range(40):
            publisher.publish(fast)
            rclpy.spin_once(node, timeout_sec=0.05)
        report["estop"] = call_trigger(node, "/l04/estop")
    print(json.dumps(report))
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    sys.exit(main())
