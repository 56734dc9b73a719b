"""Run our simulator and MuJoCo side by side on this machine and write BENCHMARKS.md.

For each env id: `rl bench sim` (whole env steps, one thread; and K = 64 envs on all cores),
tools/bench_mujoco.py (time inside mj_step only), and, as the machine's own ceiling for parallel
work, one single-threaded `rl bench sim` process per core run at the same time (their rates
summed: nothing is shared between them but the machine), alternated `--repeats` times; the table
gives medians and the ratios. Each measurement runs at least `--steps` env steps and is lengthened
to last about `--seconds` (calibrated per id by a short first run), since a fraction of a second
is too short to time on a shared machine. Needs a release build of `rl`
(cargo build --release -p rl).

With `--rapier`, each id is also run on the rapier engine (`rl bench sim --kwargs
'{"physics":"rapier"}'`, one thread, default substeps and, with `--rapier-substeps S`, S substeps
too) beside the same mj_step figure, with the resident memory per env instance of each engine
(`rss_bytes_per_env` of a 64-env run), written to BENCHMARKS-rapier.md.

Usage: python tools/bench_compare.py [--envs Hopper-v4,Hopper-v5] [--steps 100000] [--seconds 3] [--repeats 3]
       python tools/bench_compare.py --rapier [--rapier-substeps 4] --envs Hopper-v4,Walker2d-v4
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


def ours_cmd(env_id, steps, envs=1, threads=1, kwargs=None):
    return [RL, "bench", "sim", "--env", env_id, "--steps", str(steps), "--envs", str(envs),
            "--threads", str(threads), "--kwargs", json.dumps(kwargs or {}), "--json"]


def ours_json(env_id, steps, envs=1, threads=1, kwargs=None):
    out = subprocess.run(ours_cmd(env_id, steps, envs, threads, kwargs), check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def ours(env_id, steps, envs=1, threads=1, kwargs=None):
    return ours_json(env_id, steps, envs, threads, kwargs)["env_steps_per_s"]


def independent(env_id, steps, processes):
    """Summed env steps/s of `processes` one-thread, one-env runs started together."""
    procs = [subprocess.Popen(ours_cmd(env_id, steps), stdout=subprocess.PIPE, text=True) for _ in range(processes)]
    total = 0.0
    for p in procs:
        out, _ = p.communicate()
        if p.returncode != 0:
            raise RuntimeError(f"rl bench sim --env {env_id} exited with {p.returncode}")
        total += json.loads(out)["env_steps_per_s"]
    return total


def cpu_name():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def rapier_table(a):
    """Our two engines and mj_step, one thread each, side by side per id."""
    variants = [("default substeps", {"physics": "rapier"})]
    if a.rapier_substeps:
        variants.append((f"{a.rapier_substeps} substeps", {"physics": "rapier", "rapier_substeps": a.rapier_substeps}))
    rows = []
    for env_id in a.envs.split(","):
        mj_steps = max(a.steps, int(ours(env_id, 2000) * a.seconds))
        rap_steps = [max(2000, int(ours(env_id, 500, kwargs=k) * a.seconds)) for _, k in variants]
        o1, mj, rap = [], [], [[] for _ in variants]
        for _ in range(a.repeats):
            o1.append(ours(env_id, mj_steps))
            mj.append(bench(env_id, a.steps, 0)["env_steps_per_s"])
            for i, (_, k) in enumerate(variants):
                rap[i].append(ours(env_id, rap_steps[i], kwargs=k))
        mem = [ours_json(env_id, 6400, envs=64)["rss_bytes_per_env"],
               ours_json(env_id, 640, envs=64, kwargs=variants[0][1])["rss_bytes_per_env"]]
        r = (env_id, statistics.median(o1), statistics.median(mj), [statistics.median(x) for x in rap], mem)
        rows.append(r)
        print(f"{env_id}: mujoco engine {r[1]:.0f}, mj_step {r[2]:.0f}, rapier {', '.join(f'{x:.0f}' for x in r[3])}",
              file=sys.stderr)
    cols = " | ".join(f"rapier, {name} | vs mj_step" for name, _ in variants)
    lines = [
        "# Benchmarks: the rapier engine", "",
        "One thread each, measured side by side in one run of `python tools/bench_compare.py --rapier "
        f"--envs {a.envs} --steps {a.steps} --seconds {a.seconds} --repeats {a.repeats}"
        + (f" --rapier-substeps {a.rapier_substeps}" if a.rapier_substeps else "") + "` (medians of the repeats).", "",
        f"Machine: {cpu_name()}, {os.cpu_count()} cores. MuJoCo side: {version_text()}.", "",
        "- **MuJoCo engine**: `rl bench sim --env ID` (whole env steps, uniform random actions, reset on termination).",
        f"- **mj_step**: `tools/bench_mujoco.py ID --steps {a.steps}` (time inside mj_step only).",
        "- **rapier**: `rl bench sim --env ID --kwargs '{\"physics\":\"rapier\"}'` (whole env steps as above).",
        "- **memory**: resident bytes per env instance of a 64-env `rl bench sim`.", "",
        f"| env | MuJoCo engine (env steps/s) | mj_step | {cols} | memory per env, MuJoCo engine / rapier (KiB) |",
        "|---|---:|---:|" + "---:|---:|" * len(variants) + "---:|",
    ]
    for env_id, o1, mj, rap, mem in rows:
        cells = " | ".join(f"{x:,.0f} | {x / mj:.2f}x" for x in rap)
        kib = " / ".join("-" if m is None else f"{m / 1024:,.0f}" for m in mem)
        lines.append(f"| {env_id} | {o1:,.0f} | {mj:,.0f} | {cells} | {kib} |")
    out = a.out if a.out != DEFAULT_OUT else os.path.join(ROOT, "BENCHMARKS-rapier.md")
    with open(out, "w") as f:
        f.write("\n".join(lines) + "\n")


DEFAULT_OUT = os.path.join(ROOT, "BENCHMARKS.md")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--envs", default="Hopper-v4,Hopper-v5")
    ap.add_argument("--steps", type=int, default=100000)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=DEFAULT_OUT)
    ap.add_argument("--rapier", action="store_true", help="compare the rapier engine (BENCHMARKS-rapier.md)")
    ap.add_argument("--rapier-substeps", type=int, default=0, help="with --rapier: also this many substeps")
    a = ap.parse_args()
    if a.rapier:
        return rapier_table(a)
    cores = os.cpu_count()
    rows = []
    for env_id in a.envs.split(","):
        steps = max(a.steps, int(ours(env_id, 2000) * a.seconds))
        o1, ok, mj, ind = [], [], [], []
        for _ in range(a.repeats):
            o1.append(ours(env_id, steps))
            mj.append(bench(env_id, a.steps, 0)["env_steps_per_s"])
            ok.append(ours(env_id, steps * cores, envs=64, threads=cores))
            ind.append(independent(env_id, steps, cores))
        r = (env_id, steps, statistics.median(o1), statistics.median(mj), statistics.median(ok), statistics.median(ind))
        rows.append(r)
        print(f"{env_id}: ours {r[2]:.0f}, mujoco {r[3]:.0f}, ratio {r[2] / r[3]:.2f}; 64 envs on {cores} threads {r[4]:.0f} "
              f"({r[4] / r[2]:.2f}x); {cores} independent processes {r[5]:.0f} ({r[5] / r[2]:.2f}x)", file=sys.stderr)
    lines = [
        "# Benchmarks", "",
        "Simulator throughput, measured side by side in one run of `python tools/bench_compare.py "
        f"--envs {a.envs} --steps {a.steps} --seconds {a.seconds} --repeats {a.repeats}` (medians of the repeats; "
        "N per id in the table, lengthened from `--steps` to last about `--seconds`).", "",
        f"Machine: {cpu_name()}, {cores} cores. MuJoCo side: {version_text()}.", "",
        "- **ours, 1 thread**: `rl bench sim --env ID --steps N` (whole env steps: physics, observation, reward; uniform random actions, reset on termination).",
        f"- **MuJoCo mj_step**: `tools/bench_mujoco.py ID --steps {a.steps}` (time inside mj_step only; same actions and resets; "
        "the Python loop around mj_step is not timed, so this runs long enough at `--steps`).",
        f"- **ours, 64 envs**: `rl bench sim --env ID --steps {cores}N --envs 64 --threads {cores}`.",
        f"- **{cores} independent processes**: {cores} copies of the one-thread run started together, their "
        "rates summed: what this machine's cores give to work that shares nothing, the ceiling for the "
        "vectorised column.", "",
        f"| env | N | ours, 1 thread (env steps/s) | MuJoCo mj_step, 1 thread | ratio | ours, 64 envs on {cores} threads "
        f"| vs 1 thread | {cores} independent processes | vs 1 thread | 64 envs / independent |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for env_id, steps, o1, mj, ok, ind in rows:
        lines.append(f"| {env_id} | {steps:,} | {o1:,.0f} | {mj:,.0f} | {o1 / mj:.2f}x | {ok:,.0f} | {ok / o1:.2f}x "
                     f"| {ind:,.0f} | {ind / o1:.2f}x | {ok / ind:.2f} |")
    with open(a.out, "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
