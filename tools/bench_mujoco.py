"""MuJoCo's side of the simulator benchmark: env steps per second counting only the time inside
mj_step (frame_skip physics steps per env step), with uniform random actions and a reset
(Gymnasium's reset_model, not timed) whenever the env terminates or reaches 1000 steps.

Usage: python tools/bench_mujoco.py Hopper-v4 [--steps 100000] [--seed 0] [--json]
"""
import argparse
import json
import time

import mujoco
import numpy as np

from common import make, versions


def bench(env_id, steps, seed):
    env, u = make(env_id)
    m, d = u.model, u.data
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low.astype(float), env.action_space.high.astype(float)
    env.reset(seed=seed)
    inside = 0.0
    t_ep = 0
    resets = 0
    for _ in range(steps):
        d.ctrl[:] = rng.uniform(low, high)
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, nstep=u.frame_skip)
        inside += time.perf_counter() - t0
        t_ep += 1
        if (hasattr(u, "terminated") and u.terminated) or (not hasattr(u, "terminated") and not u.is_healthy) or t_ep >= 1000:
            env.reset()
            t_ep = 0
            resets += 1
    return {"env": env_id, "env_steps_per_s": steps / inside, "steps": steps, "seconds_in_mj_step": inside,
            "resets": resets, "frame_skip": u.frame_skip, **versions()}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("env_id")
    ap.add_argument("--steps", type=int, default=100000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    r = bench(a.env_id, a.steps, a.seed)
    print(json.dumps(r) if a.json else f"{a.env_id}: {r['env_steps_per_s']:.0f} env steps/s inside mj_step ({r['resets']} resets)")


if __name__ == "__main__":
    main()
