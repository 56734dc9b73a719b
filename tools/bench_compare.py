"""Run our simulator and MuJoCo side by side on this machine and write BENCHMARKS.md.

For each env id: `rl bench sim` (whole env steps, one thread; and K = 64 envs on all cores) and
tools/bench_mujoco.py (time inside mj_step only), alternated `--repeats` times; the table gives
medians and the ratio ours / MuJoCo. Needs a release build of `rl` (cargo build --release -p rl).

Usage: python tools/bench_compare.py [--envs Hopper-v4,Hopper-v5] [--steps 100000] [--repeats 3]
"""
import argparse
import json
import os
import platform
import statistics
import subprocess
import sys

from bench_mujoco import bench
from common import version_text

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
RL = os.path.join(ROOT, "target", "release", "rl")


def ours(env_id, steps, envs=1, threads=1):
    out = subprocess.run([RL, "bench", "sim", "--env", env_id, "--steps", str(steps), "--envs", str(envs),
                          "--threads", str(threads), "--json"], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)["env_steps_per_s"]


def cpu_name():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--envs", default="Hopper-v4,Hopper-v5")
    ap.add_argument("--steps", type=int, default=100000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=os.path.join(ROOT, "BENCHMARKS.md"))
    a = ap.parse_args()
    cores = os.cpu_count()
    rows = []
    for env_id in a.envs.split(","):
        o1, ok, mj = [], [], []
        for _ in range(a.repeats):
            o1.append(ours(env_id, a.steps))
            mj.append(bench(env_id, a.steps, 0)["env_steps_per_s"])
            ok.append(ours(env_id, a.steps * 2, envs=64, threads=cores))
        r = (env_id, statistics.median(o1), statistics.median(mj), statistics.median(ok))
        rows.append(r)
        print(f"{env_id}: ours {r[1]:.0f}, mujoco {r[2]:.0f}, ratio {r[1] / r[2]:.2f}; 64 envs on {cores} threads {r[3]:.0f} ({r[3] / r[1]:.2f}x)", file=sys.stderr)
    lines = [
        "# Benchmarks", "",
        "Simulator throughput, measured side by side in one run of `python tools/bench_compare.py "
        f"--envs {a.envs} --steps {a.steps} --repeats {a.repeats}` (medians of the repeats).", "",
        f"Machine: {cpu_name()}, {cores} cores. MuJoCo side: {version_text()}.", "",
        "- **ours, 1 thread**: `rl bench sim --env ID --steps N` (whole env steps: physics, observation, reward; uniform random actions, reset on termination).",
        "- **MuJoCo mj_step**: `tools/bench_mujoco.py ID --steps N` (time inside mj_step only; same actions and resets).",
        f"- **ours, 64 envs**: `rl bench sim --env ID --steps 2N --envs 64 --threads {cores}`.", "",
        f"| env | ours, 1 thread (env steps/s) | MuJoCo mj_step, 1 thread | ratio | ours, 64 envs on {cores} threads | vs 1 thread |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for env_id, o1, mj, ok in rows:
        lines.append(f"| {env_id} | {o1:,.0f} | {mj:,.0f} | {o1 / mj:.2f}x | {ok:,.0f} | {ok / o1:.2f}x |")
    with open(a.out, "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
