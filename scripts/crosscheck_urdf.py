#!/usr/bin/env python3
"""Cross-checks gaitlab's model against Pinocchio and MuJoCo through the exported URDF.

Usage: crosscheck_urdf.py GAITLAB_BINARY
Loads `gaitlab robot urdf` in Pinocchio and MuJoCo, and at seeded random states compares
gaitlab's M(q), bias c(q, dq) and contact-point positions with Pinocchio's CRBA, RNEA and frame
placements, and M(q) with MuJoCo's mj_fullM. Exits 1 on a mismatch.
"""
import json
import subprocess
import sys
import tempfile

import numpy as np

gaitlab = sys.argv[1]
urdf = subprocess.run([gaitlab, "robot", "urdf"], check=True, capture_output=True, text=True).stdout
# The URDF's two slider links carry 1e-6 kg each: compare to that relative accuracy.
TOL = 1e-5
rng = np.random.default_rng(7)
failures = 0
checks = 0


def gaitlab_eval(q, dq):
    out = subprocess.run(
        [gaitlab, "robot", "eval", "--q", ",".join(repr(float(x)) for x in q), "--dq", ",".join(repr(float(x)) for x in dq)],
        check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def check(name, ours, theirs):
    global failures, checks
    checks += 1
    err = np.max(np.abs(np.asarray(ours) - np.asarray(theirs)))
    scale = 1.0 + np.max(np.abs(theirs))
    ok = err <= TOL * scale
    failures += not ok
    print(f"{'ok  ' if ok else 'FAIL'} {name}: max |difference| = {err:.2e}")


states = []
for _ in range(5):
    q = np.concatenate([[rng.uniform(-1, 1), rng.uniform(0.6, 0.9), rng.uniform(-0.4, 0.4)],
                        rng.uniform([-1.6, 0, -0.8] * 2, [1.6, 1.5, 0.8] * 2)])
    states.append((q, rng.uniform(-2, 2, 9)))

import pinocchio as pin

model = pin.buildModelFromXML(urdf)
data = model.createData()
assert model.nq == 9 and model.nv == 9, (model.nq, model.nv)
frames = {n: model.getFrameId(n) for n in ["st_heel", "st_toe", "sw_heel", "sw_toe"]}
for i, (q, dq) in enumerate(states):
    ours = gaitlab_eval(q, dq)
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    check(f"pinocchio M, state {i}", ours["M"], M)
    c = pin.rnea(model, data, q, dq, np.zeros(9))
    check(f"pinocchio bias, state {i}", ours["bias"], c)
    pin.framesForwardKinematics(model, data, q)
    for name, fid in frames.items():
        p = data.oMf[fid].translation
        check(f"pinocchio {name} position, state {i}", ours["contacts"][name]["p"], [p[0], p[2]])

import mujoco

with tempfile.NamedTemporaryFile("w", suffix=".urdf") as f:
    f.write(urdf)
    f.flush()
    m = mujoco.MjModel.from_xml_path(f.name)
d = mujoco.MjData(m)
assert m.nq == 9, m.nq
for i, (q, dq) in enumerate(states):
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    M = np.zeros((9, 9))
    mujoco.mj_fullM(m, d, M) if int(mujoco.__version__.split(".")[0]) >= 4 else mujoco.mj_fullM(m, M, d.qM)
    check(f"mujoco M, state {i}", gaitlab_eval(q, dq)["M"], M)

print(f"crosscheck: {checks - failures} passed, {failures} failed")
sys.exit(1 if failures else 0)
