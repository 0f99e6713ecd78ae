"""What the rclpy peers in tests/ share (ros2_peer.py, lan_peer.py)."""
import rclpy
from std_srvs.srv import Trigger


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
