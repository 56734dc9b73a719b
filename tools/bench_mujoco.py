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
    """Step the Gymnasium env (its own termination and TimeLimit decide the resets) and count
    only the time spent inside mujoco.mj_step."""
    env, u = make(env_id)
    inside = [0.0]
    real_step = mujoco.mj_step

    def timed_step(*args, **kwargs):
        t0 = time.perf_counter()
        real_step(*args, **kwargs)
        inside[0] += time.perf_counter() - t0

    mujoco.mj_step = timed_step
    try:
        env.action_space.seed(seed)
        env.reset(seed=seed)
        resets = 0
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
                resets += 1
    finally:
        mujoco.mj_step = real_step
    return {"env": env_id, "env_steps_per_s": steps / inside[0], "steps": steps, "seconds_in_mj_step": inside[0],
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
