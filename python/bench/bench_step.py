"""Speed from Python, side by side in one run (issue 47's targets; not a test):

- one env's ``step``: ``gymnasium.make("locomotion/Hopper-v4")`` against
  ``gymnasium.make("Hopper-v4")`` (real MuJoCo), random actions, reset on episode end;
- ``VectorEnv`` of 64 envs on 2 threads against EnvPool (same num_envs, num_threads, random
  actions) on Hopper-v4, Ant-v4 and Humanoid-v4.

Each pair is timed in alternation, ``--repeats`` times, and the median ratio reported (ratios, not
absolute times: name the CPU with the figures). Needs ``mujoco`` and ``envpool`` installed:
``pip install mujoco==4.0.1 envpool==1.2.5``; ``python python/bench/bench_step.py``.
"""

import argparse
import json
import platform
import statistics
import time
import warnings

import gymnasium as gym
import numpy as np

import locomotion_gym

warnings.filterwarnings("ignore")


def single_steps_per_s(env, steps, rng):
    env.reset(seed=0)
    actions = rng.uniform(-1, 1, (steps,) + env.action_space.shape).astype(np.float32)
    t = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - t)


def vector_steps_per_s(step, reset, shape, batches, rng):
    reset()
    actions = rng.uniform(-1, 1, (batches,) + shape)
    t = time.perf_counter()
    for a in actions:
        step(a)
    return batches * shape[0] / (time.perf_counter() - t)


def cpu_name():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--steps", type=int, default=20000, help="single-env steps per timing")
    p.add_argument("--batches", type=int, default=300, help="vector steps per timing")
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--ids", default="Hopper-v4,Ant-v4,Humanoid-v4")
    args = p.parse_args()
    rng = np.random.default_rng(0)
    out = {"cpu": cpu_name(), "repeats": args.repeats, "results": []}

    ours, theirs = gym.make("locomotion/Hopper-v4"), gym.make("Hopper-v4")
    a, b = [], []
    for _ in range(args.repeats):
        a.append(single_steps_per_s(ours, args.steps, rng))
        b.append(single_steps_per_s(theirs, args.steps, rng))
    out["results"].append({"what": "Env.step Hopper-v4", "ours": statistics.median(a),
                           "gymnasium_mujoco": statistics.median(b),
                           "ratio": statistics.median(x / y for x, y in zip(a, b))})

    import envpool

    k, t = args.num_envs, args.threads
    for env_id in args.ids.split(","):
        v = locomotion_gym.VectorEnv(env_id, k, threads=t)
        e = envpool.make(env_id, env_type="gymnasium", num_envs=k, num_threads=t, seed=0)
        shape = v.action_space.shape
        a, b = [], []
        for _ in range(args.repeats):
            a.append(vector_steps_per_s(v.step, lambda: v.reset(seed=0), shape, args.batches, rng))
            b.append(vector_steps_per_s(e.step, e.reset, shape, args.batches, rng))
        out["results"].append({"what": f"VectorEnv {env_id} x{k} on {t} threads", "ours": statistics.median(a),
                               "envpool": statistics.median(b),
                               "ratio": statistics.median(x / y for x, y in zip(a, b))})
    print(json.dumps(out, indent=1))
    for r in out["results"]:
        other = r.get("gymnasium_mujoco", r.get("envpool"))
        print(f"{r['what']:<40} ours {r['ours']:>10.0f} steps/s  other {other:>10.0f}  ratio {r['ratio']:.2f}")


if __name__ == "__main__":
    main()
