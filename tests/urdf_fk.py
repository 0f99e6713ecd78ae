"""Poses models/l04.urdf with yourdfpy, a URDF parser no one here wrote (tests/urdf.rs).

stdin: {"urdf": PATH, "configs": [{JOINT: VALUE, ...}, ...]}
stdout: {"actuated": [JOINT, ...], "mass_kg": M, "feet": [[foot_l xyz, foot_r xyz], ...]}
(the feet in the base link's frame, m).
"""
import json
import sys

import yourdfpy

request = json.load(sys.stdin)
robot = yourdfpy.URDF.load(request["urdf"], build_scene_graph=True, load_meshes=False)
answer = {
    "actuated": list(robot.actuated_joint_names),
    "mass_kg": sum(link.inertial.mass for link in robot.robot.links if link.inertial is not None),
    "feet": [],
}
for config in request["configs"]:
    robot.update_cfg(config)
    answer["feet"].append([robot.get_transform(foot, "base")[:3, 3].tolist() for foot in ("foot_l", "foot_r")])
json.dump(answer, sys.stdout)
