"""A real ROS 2 node (rclpy, Fast DDS) looking at the L04 suite: the graph, /joint_states, /l04/stand,
pd's parameters, and the custom topics with the l04_msgs types colcon built from msgs/l04_msgs
(launch_scripts/setup_colcon.sh), one of which it publishes back.

Run by tests/suite.rs inside the suite's ROS domain with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
Prints one JSON object on stdout; the Rust test asserts on it.
"""
import json
import math
import sys
import time

import rclpy
from l04_msgs.msg import ControlMode, GaitState, JointEfforts, JointTargets, MotorCommand, MotorState, PolicyAction
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros2_common import call_trigger  # tests/, this script's directory
from sensor_msgs.msg import JointState

# The suite's custom topics and their l04_msgs types (crates/l04_ros/src/topics.rs).
CUSTOM_TOPICS = {
    "/gait/state": GaitState,
    "/policy/action": PolicyAction,
    "/joint_targets": JointTargets,
    "/joint_efforts": JointEfforts,
    "/hw/motor_state": MotorState,
    "/hw/motor_command": MotorCommand,
}
# What the peer publishes for the suite to read (tests/suite.rs checks the same values).
PEER_TOPIC = "/ros2_peer/action"
PEER_ACTION = [0.01, -0.02, 0.03, -0.04, 0.05, -0.06]

WANTED_NODES = {"fake_hw", "bridge", "gait", "pd"}


def finite(values):
    return all(math.isfinite(v) for v in values)


def read_custom_topics(node):
    """A few seconds of each custom topic, summarised: counts, sizes, and what must hold."""
    received = {topic: [] for topic in CUSTOM_TOPICS}
    subscriptions = [
        node.create_subscription(kind, topic, received[topic].append, 50) for topic, kind in CUSTOM_TOPICS.items()
    ]
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline and min(len(r) for r in received.values()) < 40:
        rclpy.spin_once(node, timeout_sec=0.05)
    for subscription in subscriptions:
        node.destroy_subscription(subscription)
    gait, actions = received["/gait/state"], received["/policy/action"]
    ticks = [g.tick for g in gait]
    summary = {topic: {"count": len(r)} for topic, r in received.items()}
    summary["/gait/state"].update(
        phases_in_range=all(0.0 <= g.phase < 1.0 for g in gait),
        tick_steps=sorted({b - a for a, b in zip(ticks, ticks[1:])}),
        finite=all(finite(g.feedforward) and finite(g.residual) for g in gait),
    )
    summary["/policy/action"].update(
        sizes=sorted({len(a.action) for a in actions}),
        finite=all(finite(a.action) and finite(a.command) for a in actions),
        # Each action answers a policy step gait published (those before the peer listened aside).
        answer_gait_ticks=all(a.gait_tick in set(ticks) for a in actions if ticks and a.gait_tick >= ticks[0]),
    )
    for topic in ("/joint_targets", "/joint_efforts", "/hw/motor_state", "/hw/motor_command"):
        messages = received[topic]
        summary[topic].update(
            sizes=sorted({len(m.position) for m in messages}),
            finite=all(finite(m.position) for m in messages),
            ticks_increase=all(b.tick > a.tick for a, b in zip(messages, messages[1:])),
        )
    return summary


def read_mode(node):
    """/l04/mode as a late joiner gets it (the latched sample first), until STAND comes."""
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    modes = []
    subscription = node.create_subscription(ControlMode, "/l04/mode", modes.append, latched)
    deadline = time.monotonic() + 10.0
    while not any(m.mode == ControlMode.STAND for m in modes) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_subscription(subscription)
    return [{"mode": m.mode, "reason": m.reason} for m in modes]


def publish_action(node):
    """Five PolicyActions on PEER_TOPIC once the suite's probe has subscribed."""
    publisher = node.create_publisher(PolicyAction, PEER_TOPIC, 10)
    deadline = time.monotonic() + 10.0
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    if publisher.get_subscription_count() == 0:
        return 0
    # Matched here is not yet matched there: RustDDS drops samples of a writer it has not
    # discovered, and Fast DDS repairs them only at its next heartbeat (3 s).
    settle = time.monotonic() + 1.0
    while time.monotonic() < settle:
        rclpy.spin_once(node, timeout_sec=0.05)
    for i in range(5):
        message = PolicyAction()
        message.gait_tick = 25 * (i + 1)
        message.action = PEER_ACTION
        message.command = [0.3, 0.0, -0.1]
        publisher.publish(message)
        rclpy.spin_once(node, timeout_sec=0.05)
    # Reliable: a lost sample is resent after the next heartbeat; stay for it.
    end = time.monotonic() + 3.5
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    return 5


def main():
    rclpy.init()
    node = Node("ros2_peer")
    report = {"nodes": [], "topics": {}, "joint_states": 0, "names": [], "stand": None, "services": {}, "custom": {}}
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

    # Stand first: in damping the robot sinks to the floor within seconds.
    report["stand"] = call_trigger(node, "/l04/stand")
    report["mode"] = read_mode(node)
    report["custom"] = read_custom_topics(node)
    report["published"] = publish_action(node)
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
