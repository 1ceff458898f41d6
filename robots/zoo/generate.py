#!/usr/bin/env python3
"""Writes the robot zoo: planar7 (`gaitlab robot show`) varied one property at a time.

Run from this folder: `gaitlab robot show --out planar7.json && python3 generate.py`.
Each variant changes what its name says and nothing else; README.md lists them.
"""
import copy
import json
import os

HERE = os.path.dirname(os.path.abspath(__file__))


def scale_link(link, k):
    """A link k times as long: its COM moves with it, its inertia grows as k²."""
    link["length"] *= k
    link["com"] = [c * k for c in link["com"]]
    link["inertia"] *= k * k


def scale_mass(robot, k, parts=("torso", "thigh", "shank", "foot")):
    """Masses and inertias of `parts` times k (the geometry unchanged)."""
    for p in parts:
        robot[p]["mass"] *= k
        robot[p]["inertia"] *= k


def scale_foot(robot, k):
    """A foot k times as long (heel, toe and COM along it; its height unchanged)."""
    foot = robot["foot"]
    for key in ("com", "heel", "toe"):
        foot[key] = [foot[key][0] * k, foot[key][1]]
    foot["inertia"] *= k * k


def scale_torques(robot, k):
    for joint in robot["torque_limits"]:
        robot["torque_limits"][joint] *= k


def thigh_over_shank(robot, ratio):
    """The same leg length split as thigh/shank = ratio."""
    leg = robot["thigh"]["length"] + robot["shank"]["length"]
    thigh = leg * ratio / (1.0 + ratio)
    scale_link(robot["thigh"], thigh / robot["thigh"]["length"])
    scale_link(robot["shank"], (leg - thigh) / robot["shank"]["length"])


def ankle_dorsiflexion(robot, lower):
    """The ankle's lower limit (dorsiflexion, toe up) at `lower` rad."""
    robot["joint_limits"]["ankle"][0] = lower


def torso_com(robot, z):
    robot["torso"]["com"] = [0.0, z]


VARIANTS = {
    "light": lambda r: scale_mass(r, 0.4),
    "heavy": lambda r: (scale_mass(r, 2.5), scale_torques(r, 2.5)),
    "short-legs": lambda r: (scale_link(r["thigh"], 0.5), scale_link(r["shank"], 0.5)),
    "long-legs": lambda r: (scale_link(r["thigh"], 1.5), scale_link(r["shank"], 1.5)),
    "short-thigh": lambda r: thigh_over_shank(r, 0.6),
    "long-thigh": lambda r: thigh_over_shank(r, 1.7),
    "short-foot": lambda r: scale_foot(r, 0.6),
    "long-foot": lambda r: scale_foot(r, 1.6),
    # long-foot with 0.2 rad more dorsiflexion: the limit that ends P1's branch for a long foot.
    "long-foot-wide-ankle": lambda r: (scale_foot(r, 1.6), ankle_dorsiflexion(r, -1.0)),
    "low-torso-com": lambda r: torso_com(r, -0.10),
    "high-torso-com": lambda r: torso_com(r, 0.60),
    "weak": lambda r: scale_torques(r, 0.4),
    "heavy-torso": lambda r: (
        scale_mass(r, 1.5, ("torso",)),
        scale_mass(r, 0.5, ("thigh", "shank", "foot")),
    ),
}


def main():
    with open(os.path.join(HERE, "planar7.json")) as f:
        base = json.load(f)
    for name, change in VARIANTS.items():
        robot = copy.deepcopy(base)
        robot["name"] = name
        change(robot)
        with open(os.path.join(HERE, f"{name}.json"), "w") as f:
            json.dump(robot, f, indent=2)
            f.write("\n")


if __name__ == "__main__":
    main()
