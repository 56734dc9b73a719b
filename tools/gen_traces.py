"""Generate real-MuJoCo reference traces (format mujoco-trace/1, JSON Lines) for our fidelity tests.

Usage: python tools/gen_traces.py Hopper-v4 [--episodes 10] [--steps 55] [--seed 0] [--out FILE]
       [--policy FILE.safetensors]
(default output tests/data/<env>.trace.jsonl.gz; a name ending in .gz is gzipped)

With --policy the actions are a policy's (an `rl train` export, its deterministic action), every
episode from Gymnasium's reset: a trace of the states that policy's gait visits in real MuJoCo, to
replay on an engine (`rl replay --trace FILE --kwargs '{"physics":"rapier"}' --report`) and see
where that gait meets a different physics. Such traces are diagnostics, not fidelity references.

Line 1 is a header; each further line is one env step from a given state: the generator calls the
unwrapped env's set_state(qpos, qvel) right before step(action), so every line stands alone. Episodes
cycle through action kinds (random, smooth random, passive zeros, out-of-bounds random) and start
states (Gymnasium's reset, or the reset state lifted into the air so the first steps are contact
free). Episodes run on after `terminated` (the flag is recorded) to cover fallen states too.
Beside the contract's fields each line records `nefc` (MuJoCo's active constraint rows at the state)
and `next_nefc` (at the next state), so tests can pick constraint-free lines, and `qfrc_passive`
(MuJoCo's passive forces at the state: springs, damping, fluid).
"""
import argparse
import gzip
import json
import os

import mujoco
import numpy as np

from common import floats, make, versions

KINDS = ["random", "smooth", "passive", "random_oob"]


def constraint_rows(m, qpos, qvel):
    """(nefc, ncon, qfrc_passive) of MuJoCo's forward pass at a state."""
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(m, d)
    return int(d.nefc), int(d.ncon), d.qfrc_passive.copy()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("env_id")
    ap.add_argument("--episodes", type=int, default=12)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--lift", type=float, default=0.6, help="height added to the root in lifted episodes")
    ap.add_argument("--kwargs", default="{}", help="JSON keyword arguments for gymnasium.make")
    ap.add_argument("--out")
    ap.add_argument("--policy", help="take the actions from this exported policy (kind 'policy')")
    a = ap.parse_args()
    policy = None
    if a.policy:
        from run_policy_mujoco import load_policy
        policy = load_policy(a.policy)
    kwargs = json.loads(a.kwargs)
    env, u = make(a.env_id, **kwargs)
    m = u.model
    rng = np.random.default_rng(a.seed)
    low, high = env.action_space.low.astype(float), env.action_space.high.astype(float)
    out = a.out or os.path.join(os.path.dirname(__file__), "..", "tests", "data", f"{a.env_id}.trace.jsonl.gz")
    opener = gzip.open if out.endswith(".gz") else open
    with opener(out, "wt") as f:
        header = {"format": "mujoco-trace/1", "env": a.env_id, "kwargs": kwargs, "nq": int(m.nq),
                  "nv": int(m.nv), "nu": int(m.nu), "obs_dim": int(env.observation_space.shape[0]),
                  "dt": float(u.dt), **versions(), "seed": a.seed,
                  "generator": "tools/gen_traces.py", **({"policy": a.policy} if a.policy else {})}
        f.write(json.dumps(header) + "\n")
        for ep in range(a.episodes):
            kind = "policy" if policy else KINDS[ep % len(KINDS)]
            lifted = not policy and (ep // len(KINDS)) % 2 == 1
            obs, _ = env.reset(seed=a.seed * 1000 + ep)
            qpos, qvel = u.data.qpos.copy(), u.data.qvel.copy()
            if lifted:
                qpos[root_height_index(m)] += a.lift
            act = np.zeros(m.nu)
            for t in range(a.steps):
                if kind == "policy":
                    act = policy(obs)
                elif kind == "passive":
                    act = np.zeros(m.nu)
                elif kind == "smooth":
                    act = 0.8 * act + 0.2 * rng.uniform(low, high) * 2.0
                    act = np.clip(act, low, high)
                elif kind == "random_oob":
                    act = rng.uniform(1.5 * low, 1.5 * high)
                else:
                    act = rng.uniform(low, high)
                nefc, ncon, qfrc_passive = constraint_rows(m, qpos, qvel)
                u.set_state(qpos, qvel)
                obs, reward, terminated, truncated, info = u.step(act)
                nq, nv = u.data.qpos.copy(), u.data.qvel.copy()
                next_nefc, _, _ = constraint_rows(m, nq, nv)
                line = {"episode": ep, "t": t, "qpos": floats(qpos), "qvel": floats(qvel),
                        "action": floats(act), "reward": float(reward), "terminated": bool(terminated),
                        "next_qpos": floats(nq), "next_qvel": floats(nv), "next_obs": floats(obs),
                        "ncon": ncon, "nefc": nefc, "next_nefc": next_nefc, "kind": kind,
                        "qfrc_passive": floats(qfrc_passive)}
                f.write(json.dumps(line) + "\n")
                qpos, qvel = nq, nv


def root_height_index(m):
    """qpos index of the root's height: a slide joint along z named root*, or a free joint's z."""
    for j in range(m.njnt):
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            return m.jnt_qposadr[j] + 2
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE and abs(m.jnt_axis[j][2]) > 0.99:
            return m.jnt_qposadr[j]
    return 0


if __name__ == "__main__":
    main()
