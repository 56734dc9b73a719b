"""Dump the model facts of an env's compiled MuJoCo model to tests/data/<env>.model.json: the
reference for our model-facts test (masses, inertias, joints, actuators, invweights).

Usage: python tools/dump_model.py Hopper-v4 [--out tests/data]
"""
import argparse
import json
import os

import mujoco

from common import floats, make, versions


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("env_id")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "tests", "data"))
    a = ap.parse_args()
    env, u = make(a.env_id)
    m = u.model
    nm = lambda k, i: mujoco.mj_id2name(m, k, i)
    out = {
        "format": "mujoco-model/1", "env": a.env_id, **versions(),
        "timestep": float(m.opt.timestep), "frame_skip": int(u.frame_skip),
        "nq": int(m.nq), "nv": int(m.nv), "nu": int(m.nu),
        "bodies": [{"name": nm(mujoco.mjtObj.mjOBJ_BODY, b), "mass": float(m.body_mass[b]),
                    "inertia": floats(m.body_inertia[b]), "ipos": floats(m.body_ipos[b]),
                    "iquat": floats(m.body_iquat[b]), "pos": floats(m.body_pos[b]),
                    "quat": floats(m.body_quat[b]), "invweight0": floats(m.body_invweight0[b])}
                   for b in range(m.nbody)],
        "joints": [{"name": nm(mujoco.mjtObj.mjOBJ_JOINT, j), "type": int(m.jnt_type[j]),
                    "limited": bool(m.jnt_limited[j]),
                    "range": floats(m.jnt_range[j]), "qpos0": float(m.qpos0[m.jnt_qposadr[j]]),
                    "damping": float(m.dof_damping[m.jnt_dofadr[j]]),
                    "armature": float(m.dof_armature[m.jnt_dofadr[j]]),
                    "stiffness": float(m.jnt_stiffness[j]),
                    "invweight0": float(m.dof_invweight0[m.jnt_dofadr[j]])}
                   for j in range(m.njnt)],
        "actuators": [{"joint": nm(mujoco.mjtObj.mjOBJ_JOINT, m.actuator_trnid[i, 0]),
                       "gear": float(m.actuator_gear[i, 0]), "ctrlrange": floats(m.actuator_ctrlrange[i])}
                      for i in range(m.nu)],
        "qpos0": floats(m.qpos0),
    }
    with open(os.path.join(a.out, f"{a.env_id}.model.json"), "w") as f:
        json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
