"""Zenoh from both sides of tests/lan.rs, marked samples in and the robot's traffic out.

    lan_zenoh_peer.py witness ENDPOINT DOMAIN SECONDS             (robot side, a peer on loopback)
    lan_zenoh_peer.py laptop ENDPOINT DOMAIN [CA CERTIFICATE KEY]  (laptop side, a client of the router)

The witness counts the laptop's marked samples on cmd_vel and joint_targets; the laptop puts
20 of each, counts the robot's samples (not its own) on a few keys, then calls /l04/stand and
/l04/estop (under "calls": the answer or "no answer"). One JSON line each;
a laptop the router refuses prints {"refused": why}. With CA CERTIFICATE KEY the laptop
connects over mutual TLS (a tls/ endpoint).
"""
import json
import struct
import sys
import time

import zenoh

MARK = b"LAPTOP"
role, endpoint, domain = sys.argv[1], sys.argv[2], sys.argv[3]
config = zenoh.Config()
config.insert_json5("mode", '"peer"' if role == "witness" else '"client"')
config.insert_json5("connect/endpoints", json.dumps([endpoint]))
config.insert_json5("scouting/multicast/enabled", "false")
if role == "witness":
    config.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
else:
    # Give up after one try: a refused laptop is an answer, not a reason to wait.
    config.insert_json5("connect/timeout_ms", "3000")
    config.insert_json5("connect/exit_on_failure", "true")
if len(sys.argv) == 7:
    for key, path in zip(("root_ca_certificate", "connect_certificate", "connect_private_key"), sys.argv[4:7]):
        config.insert_json5(f"transport/link/tls/{key}", json.dumps(path))
    config.insert_json5("transport/link/tls/enable_mtls", "true")


def counter(counts, marked):
    def count(sample):
        if (bytes(sample.payload.to_bytes()) == MARK) == marked:
            name = "/".join(str(sample.key_expr).split("/")[1:-2])
            counts[name] = counts.get(name, 0) + 1
    return count


def call(session, service):
    """A std_srvs/Trigger call on rmw_zenoh's key (any type hash): the answer, or "no answer"."""
    attachment = struct.pack("<qqB", 1, time.time_ns(), 16) + bytes(16)  # sequence number, time, GID
    request = bytes([0, 1, 0, 0, 0])  # CDR little-endian header, Trigger_Request's one byte
    key = f"{service}/std_srvs::srv::dds_::Trigger_/*"
    for reply in session.get(key, payload=request, attachment=attachment, timeout=3.0):
        if reply.ok is None:
            return {"error": str(reply.err.payload.to_string())}
        data = bytes(reply.ok.payload.to_bytes())  # header, bool success, padding, string
        (length,) = struct.unpack_from("<I", data, 8)
        return {"success": data[4] != 0, "message": data[12:12 + length - 1].decode()}
    return "no answer"


counts = {}
try:
    session = zenoh.open(config)
except Exception as e:  # zenoh.ZError: no session with this router
    print(json.dumps({"refused": str(e)}))
    sys.exit(0)
with session:
    if role == "witness":
        subs = [session.declare_subscriber(f"{domain}/{t}/**", counter(counts, True)) for t in ("cmd_vel", "joint_targets")]
        time.sleep(float(sys.argv[4]))
    else:
        keys = ("joint_states", "joint_targets", "diagnostics", "gait/state")
        subs = [session.declare_subscriber(f"{domain}/{t}/**", counter(counts, False)) for t in keys]
        time.sleep(1.0)
        for _ in range(20):
            session.put(f"{domain}/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_0", MARK)
            session.put(f"{domain}/joint_targets/l04_msgs::msg::dds_::JointTargets_/RIHS01_0", MARK)
            time.sleep(0.05)
        time.sleep(2.0)
        # Then the mode services as rmw_zenoh calls them: stand (not offered by default), e-stop.
        counts["calls"] = {name: call(session, f"{domain}/{name}") for name in ("l04/stand", "l04/estop")}
print(json.dumps(counts))
