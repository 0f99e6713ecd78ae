"""A real ROS 2 node (rclpy, Fast DDS) looking at the L04 suite: the graph, /joint_states, /l04/stand.

Run by tests/suite.rs inside the suite's ROS domain with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
Prints one JSON object on stdout; the Rust test asserts on it.
"""
import json
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

WANTED_NODES = {"fake_hw", "bridge", "gait", "pd"}


def call_trigger(node, service):
    """Calls a std_srvs/Trigger service: {success, message}, or None if it did not answer."""
    client = node.create_client(Trigger, service)
    if not client.wait_for_service(timeout_sec=10.0):
        return None
    future = client.call_async(Trigger.Request())
    rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
    if not future.done():
        return None
    result = future.result()
    return {"success": result.success, "message": result.message}


def main():
    rclpy.init()
    node = Node("ros2_peer")
    report = {"nodes": [], "topics": {}, "joint_states": 0, "names": [], "stand": None, "services": {}}
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
        nodes = {name for name, _ns in node.get_node_names_and_namespaces()}
        topics = dict(node.get_topic_names_and_types())
        if WANTED_NODES <= nodes and "/joint_states" in topics and "/l04/mode" in topics:
            break
    report["nodes"] = sorted(nodes)
    report["topics"] = {name: types for name, types in topics.items()}
    report["services"] = {name: types for name, types in node.get_service_names_and_types()}

    received = []
    # The default (reliable) QoS, as `ros2 topic echo` would use against a reliable publisher.
    node.create_subscription(JointState, "/joint_states", received.append, 10)
    deadline = time.monotonic() + 20.0
    while len(received) < 200 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    report["joint_states"] = len(received)
    if received:
        report["names"] = list(received[-1].name)
        report["positions"] = list(received[-1].position)

    report["stand"] = call_trigger(node, "/l04/stand")
    # Parameters: list and read pd's, tune a gain scale live, and be refused a start-up-only one.
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    params = AsyncParameterClient(node, "pd")
    if params.wait_for_services(timeout_sec=10.0):
        def call(future):
            rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
            return future.result() if future.done() else None

        listed = call(params.list_parameters())
        report["pd_parameters"] = sorted(listed.result.names) if listed else []
        got = call(params.get_parameters(["kp_scale", "tilt_limit_rad"]))
        report["pd_values"] = [v.double_value for v in got.values] if got else []
        tuned = call(params.set_parameters([Parameter("kp_scale", value=0.8)]))
        report["set_kp_scale"] = [r.successful for r in tuned.results] if tuned else []
        refused = call(params.set_parameters([Parameter("state_timeout_s", value=1.0)]))
        report["set_timeout"] = [{"ok": r.successful, "reason": r.reason} for r in refused.results] if refused else []
        after = call(params.get_parameters(["kp_scale"]))
        report["kp_scale_after"] = after.values[0].double_value if after else None
    print(json.dumps(report))
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    sys.exit(main())
