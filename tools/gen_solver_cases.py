"""Real-MuJoCo reference cases for the constraint solver's warm-started result (format
mujoco-solver/1, JSON Lines): one mj_forward each, from a state, a control and a qacc_warmstart.

Usage: python tools/gen_solver_cases.py Humanoid-v4 [--cases 120] [--seed 0] [--out FILE]
(default output tests/data/<env>.solver.jsonl.gz)

PGS (Humanoid's solver) stops short of the minimiser, where its start, its sweep order and its
stopping rule put it, so its forces are a function of the warm start as well as of the state: a
trace of states alone cannot check them. Each case here is a state the env visits (random actions
from Gymnasium's resets, lifted and dropped so that the feet, knees and hands meet the floor), the
qacc_warmstart MuJoCo carried into it from the step before, and what mj_forward then gives: the
constraint rows' kinds, their forces (efc_force), the acceleration and the solver's iterations.
Every third case takes a warm start from another state, so that the warm start's test (its cost
against none) is taken both ways.
"""
import argparse
import gzip
import json
import os

import mujoco
import numpy as np

from common import floats, make, versions


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("env_id")
    ap.add_argument("--cases", type=int, default=120)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out")
    args = ap.parse_args()
    out = args.out or os.path.join(os.path.dirname(__file__), "..", "tests", "data", f"{args.env_id}.solver.jsonl.gz")
    env, raw = make(args.env_id)
    m = raw.model
    rng = np.random.default_rng(args.seed)
    header = {"format": "mujoco-solver/1", "env": args.env_id, "nq": m.nq, "nv": m.nv, "nu": m.nu,
              "solver": int(m.opt.solver), "iterations": int(m.opt.iterations), "seed": args.seed,
              "generator": "tools/gen_solver_cases.py", **versions()}
    lines = [header]
    other_warm = np.zeros(m.nv)
    env.reset(seed=args.seed)
    raw.set_state(raw.data.qpos + np.r_[0, 0, -0.25, np.zeros(m.nq - 3)], raw.data.qvel)
    steps = 0
    while len(lines) - 1 < args.cases:
        a = rng.uniform(-1, 1, m.nu)
        _, _, terminated, _, _ = env.step(a)
        steps += 1
        d = raw.data
        if steps % 2 == 0:
            warm = d.qacc_warmstart.copy() if len(lines) % 3 else other_warm.copy()
            other_warm = d.qacc_warmstart.copy()
            case = mujoco.MjData(m)
            case.qpos[:], case.qvel[:] = d.qpos, d.qvel
            case.ctrl[:] = rng.uniform(-1, 1, m.nu)
            case.qacc_warmstart[:] = warm
            mujoco.mj_forward(m, case)
            if case.nefc > 0:
                lines.append({"qpos": floats(case.qpos), "qvel": floats(case.qvel), "ctrl": floats(case.ctrl),
                              "qacc_warmstart": floats(warm), "efc_type": [int(t) for t in case.efc_type],
                              "efc_force": floats(case.efc_force), "qacc": floats(case.qacc),
                              "niter": int(case.solver_niter[0])})
        if terminated or steps % 60 == 0:
            env.reset(seed=int(rng.integers(1 << 30)))
            lift = rng.uniform(0.0, 0.4)
            raw.set_state(raw.data.qpos + np.r_[0, 0, lift - 0.15, np.zeros(m.nq - 3)], raw.data.qvel)
    text = "".join(json.dumps(l) + "\n" for l in lines)
    tmp = out + ".tmp"
    with (gzip.open(tmp, "wt") if out.endswith(".gz") else open(tmp, "w")) as f:
        f.write(text)
    os.replace(tmp, out)
    rows = [len(l["efc_type"]) for l in lines[1:]]
    print(f"{out}: {len(lines) - 1} cases, rows {min(rows)}-{max(rows)}, "
          f"contact rows in {sum(any(t >= 5 for t in l['efc_type']) for l in lines[1:])}")


if __name__ == "__main__":
    main()
