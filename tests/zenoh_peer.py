"""A plain Zenoh peer (eclipse-zenoh, no ROS) next to the suite on Zenoh, as an rmw_zenoh node
would be: it knows only rmw_zenoh's key layout and the RIHS01 hashes `rosbags` computes.

1. lists the graph's liveliness tokens and picks /joint_states' publisher;
2. subscribes the *exact* data key of /joint_states (real hash, no wildcard) and decodes
   what arrives with rosbags, reading each sample's 33-byte attachment;
3. publishes geometry_msgs/Twist on the exact key of /zenoh_peer/cmd_vel, with an attachment,
   for the test's own subscription.
Prints one JSON line with what it saw.

Usage: zenoh_peer.py ENDPOINT DOMAIN [NODE...]   (waits up to 10 s for these nodes' tokens too)
"""
import json
import struct
import sys
import time

import zenoh
from rosbags.typesys import Stores, get_typestore

endpoint, domain = sys.argv[1], int(sys.argv[2])
expected_nodes = set(sys.argv[3:])
store = get_typestore(Stores.ROS2_KILTED)
JS = "sensor_msgs/msg/JointState"
TWIST = "geometry_msgs/msg/Twist"


def key(topic, type_name):
    pkg, kind, name = type_name.split("/")
    return f"{domain}/{topic.strip('/')}/{pkg}::{kind}::dds_::{name}_/{store.hash_rihs01(type_name)}"


config = zenoh.Config()
config.insert_json5("mode", '"peer"')
config.insert_json5("connect/endpoints", json.dumps([endpoint]))
config.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
config.insert_json5("scouting/multicast/enabled", "false")
report = {"joint_states_key": key("/joint_states", JS)}
with zenoh.open(config) as session:
    # 1. The graph, as `ros2 topic list` on rmw_zenoh reads it.
    tokens = []
    deadline = time.time() + 10
    while time.time() < deadline:
        tokens = [str(r.ok.key_expr) for r in session.liveliness().get(f"@ros2_lv/{domain}/**") if r.ok is not None]
        # Each process declares its tokens when it is up: wait for all of them, not the first.
        nodes = {t.split("/")[-1] for t in tokens if "/NN/" in t}
        if any("/MP/" in t and "/%joint_states/" in t for t in tokens) and expected_nodes <= nodes:
            break
        time.sleep(0.2)
    report["joint_states_publishers"] = [t for t in tokens if "/MP/" in t and "/%joint_states/" in t]
    report["nodes"] = sorted({t.split("/")[-1] for t in tokens if "/NN/" in t})

    # 2. /joint_states on its exact key.
    samples = []
    sub = session.declare_subscriber(report["joint_states_key"], lambda s: samples.append((bytes(s.payload.to_bytes()), s.attachment.to_bytes() if s.attachment else b"")))
    deadline = time.time() + 10
    while len(samples) < 300 and time.time() < deadline:
        time.sleep(0.05)
    sub.undeclare()
    decoded = [store.deserialize_cdr(payload, JS) for payload, _ in samples]
    report["joint_states"] = len(decoded)
    if decoded:
        report["names"] = list(decoded[0].name)
        report["positions_finite"] = all(all(p == p for p in m.position) for m in decoded)
        stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in decoded]
        report["stamps_increase"] = all(b > a for a, b in zip(stamps, stamps[1:]))
    attachments = [a for _, a in samples]
    report["attachment_sizes"] = sorted({len(a) for a in attachments})
    seqs = [struct.unpack_from("<q", a)[0] for a in attachments if len(a) == 33]
    report["sequence_increases"] = bool(seqs) and all(b > a for a, b in zip(seqs, seqs[1:]))

    # 3. A Twist for the test's subscription, on the exact key with a real attachment.
    twist = store.types[TWIST](
        linear=store.types["geometry_msgs/msg/Vector3"](x=0.125, y=0.0, z=0.0),
        angular=store.types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=-0.25),
    )
    payload = bytes(store.serialize_cdr(twist, TWIST))
    publisher = session.declare_publisher(key("/zenoh_peer/cmd_vel", TWIST))
    gid = bytes(range(16))
    for seq in range(1, 21):
        attachment = struct.pack("<qqB", seq, time.time_ns(), 16) + gid
        publisher.put(payload, attachment=attachment)
        time.sleep(0.05)
    report["twists_sent"] = 20
print(json.dumps(report))
