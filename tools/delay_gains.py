#!/usr/bin/env python3
"""Which PD gains survive actuation delay: the prior with a zero residual (`l04-train --eval
none`), stepping in place, for each gain set x delay, on the ground and on the fixed-base rig
(hanging in the air, no balance to lose: what is left is the PD loop itself).

    tools/delay_gains.py [--seconds 10] [--delays 0 2 4 6 8 10] [--set NAME HIP_KP HIP_KD ROD_KP ROD_KD ...]
                         [--pd host|driver|both]

A gain set scales the kp and kd of the hip joints and of the rods of a robot.yaml (--robot,
default params/robot.yaml; 1 1 1 1 = as it is); each run uses a params copy in a temporary directory, the delay is train.yaml's
`actuation_latency_ticks` pinned to one value (every other randomisation off). Prints one row
per gain set and PD site (`--pd`: hardware.yaml's driver_pd, the loop on the host behind
the delay or in the drivers with the delay on the setpoint): on the ground, seconds walked before the fall (the prior alone cannot balance:
it falls in a few seconds whatever the delay, so a fall much earlier than at 0 ms is the loop);
on the rig, the rms tracking error of hips (mrad) and rods (mm).
"""
import argparse
import os
import re
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HIPS = ("hip_yaw", "hip_roll", "hip_pitch_l", "hip_pitch_r")
RODS = ("rod_front_l", "rod_back_l", "rod_front_r", "rod_back_r")


def scaled_robot(text, hip_kp, hip_kd, rod_kp, rod_kd):
    def scale(line, kp, kd):
        line = re.sub(r"kp: ([0-9.]+)", lambda m: f"kp: {float(m.group(1)) * kp}", line)
        return re.sub(r"kd: ([0-9.]+)", lambda m: f"kd: {float(m.group(1)) * kd}", line)

    out = []
    for line in text.splitlines(keepends=True):
        name = line.strip().split(":")[0]
        if name in HIPS:
            line = scale(line, hip_kp, hip_kd)
        elif name in RODS:
            line = scale(line, rod_kp, rod_kd)
        out.append(line)
    return "".join(out)


def latency_config(src, ticks):
    text = open(src).read()
    rand = {
        "curriculum_iterations": "[0, 0]", "friction": "[1.0, 1.0]", "link_mass": "[1.0, 1.0]",
        "base_com_offset_m": "0.0", "actuation_latency_ticks": f"[{ticks}, {ticks}]",
        "motor_strength": "[1.0, 1.0]", "imu_gyro_noise_radps": "0.0", "imu_gyro_bias_radps": "0.0",
        "initial_joint_noise": "0.0", "push_probability": "0.0",
    }
    for key, value in rand.items():
        text, n = re.subn(rf"(\n\s+{key}: )[^#\n]+", rf"\g<1>{value}  ", text)
        if n != 1:
            sys.exit(f"train.yaml: {key} found {n} times")
    return text


def run(binary, params, config, seconds):
    out = subprocess.run(
        [binary, "--eval", "none", "--params-dir", params, "--config", config, "--randomize", "1",
         "--command", "0 0 0", "--seconds", str(seconds)],
        cwd=ROOT, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(out.stderr)
    line = out.stdout.strip().splitlines()[-1]
    walked = float(re.search(r"walked ([0-9.]+) s", line).group(1))
    hips = float(re.search(r"hips ([0-9.e+-]+) rad", line).group(1))
    rods = float(re.search(r"rods ([0-9.e+-]+) mm", line).group(1))
    return walked, "(fell)" in line, hips, rods


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--delays", type=int, nargs="+", default=[0, 2, 4, 6, 8, 10])
    ap.add_argument("--set", nargs=5, action="append", metavar=("NAME", "HIP_KP", "HIP_KD", "ROD_KP", "ROD_KD"))
    ap.add_argument("--binary", default=os.path.join(ROOT, "target/release/l04-train"))
    ap.add_argument("--pd", choices=["host", "driver", "both"], default="both", help="where the PD loop closes (hardware.yaml driver_pd)")
    ap.add_argument("--robot", default=os.path.join(ROOT, "params/robot.yaml"), help="the robot.yaml whose gains the sets scale")
    args = ap.parse_args()
    sets = args.set or [["committed", 1, 1, 1, 1]]
    with tempfile.TemporaryDirectory() as tmp:
        sites = ["host", "driver"] if args.pd == "both" else [args.pd]
        header = "| gains (hip kp, kd; rod kp, kd: x robot.yaml) | PD | where | " + " | ".join(f"{d} ms" for d in args.delays) + " |"
        print(header)
        print("|" + "---|" * (3 + len(args.delays)))
        robot = open(args.robot).read()
        for (name, *scales), site, rig in ((s, site, rig) for s in sets for site in sites for rig in (False, True)):
            scales = [float(s) for s in scales]
            params = os.path.join(tmp, f"{name}_{site}_{rig}")
            subprocess.run(["cp", "-r", os.path.join(ROOT, "params"), params], check=True)
            open(os.path.join(params, "robot.yaml"), "w").write(scaled_robot(robot, *scales))
            hardware = os.path.join(params, "hardware.yaml")
            text, n = re.subn(r"driver_pd: (true|false)", f"driver_pd: {'true' if site == 'driver' else 'false'}", open(hardware).read())
            if n != 1:
                sys.exit(f"hardware.yaml: driver_pd found {n} times")
            open(hardware, "w").write(text)
            if rig:
                hw = os.path.join(params, "fake_hw.yaml")
                text = open(hw).read()
                open(hw, "w").write(text.replace("fixed_base: false", "fixed_base: true"))
            cells = []
            for d in args.delays:
                config = os.path.join(tmp, f"latency_{d}.yaml")
                open(config, "w").write(latency_config(os.path.join(ROOT, "params/train.yaml"), d))
                walked, fell, hips, rods = run(args.binary, params, config, args.seconds)
                if rig:
                    cells.append(f"{1e3 * hips:.1f} mrad, {rods:.1f} mm")
                else:
                    cells.append(f"{walked:.2f} s" + (" fell" if fell else ""))
            label = f"{name} ({' '.join(f'{s:g}' for s in scales)})"
            print(f"| {label} | {site} | {'rig' if rig else 'ground'} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
