"""Reads a rosbag2 bag with the `rosbags` package (PyPI), as a user's Python tooling would:
the types come from the bag's own schemas, every message is deserialised. Prints JSON:
per-topic counts and types, the hashes rosbags computes from the schemas, and the values
the Rust test checks (tests/recorder.rs)."""
import json
import sys

from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

store = get_typestore(Stores.EMPTY)
out = {"topics": {}, "hashes": {}, "cmd_vel": [], "joint_states": {}}
with Reader(sys.argv[1]) as reader:
    types = {}
    for c in reader.connections:
        types.update(get_types_from_msg(c.msgdef.data, c.msgtype))
    store.register(types)
    for c in reader.connections:
        out["hashes"][c.msgtype] = store.hash_rihs01(c.msgtype)
    for c, stamp_ns, raw in reader.messages():
        msg = store.deserialize_cdr(raw, c.msgtype)
        t = out["topics"].setdefault(c.topic, {"type": c.msgtype, "count": 0})
        t["count"] += 1
        if c.topic == "/cmd_vel":
            out["cmd_vel"].append([msg.linear.x, msg.linear.y, msg.angular.z])
        elif c.topic == "/joint_states":
            js = out["joint_states"]
            js.setdefault("names", list(msg.name))
            js["last_position_len"] = len(msg.position)
            js["finite"] = js.get("finite", True) and all(abs(v) < 1e9 for v in msg.position)
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            # Increasing, but the start-up tick may repeat before the next one (fake_hw re-offers it
            # until the first command), as tests/recorder.rs allows for tick 0 alone.
            first = js.setdefault("first_stamp", stamp)
            last = js.get("last_stamp", -1.0)
            js["increasing"] = js.get("increasing", True) and (stamp > last or stamp == last == first)
            js["last_stamp"] = stamp
print(json.dumps(out))
