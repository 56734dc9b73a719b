"""Evaluation curves of `rl train` runs as a Markdown table (standard library only).

  python tools/curves.py RUN_DIR [RUN_DIR ...] [--every 50000]

Each RUN_DIR holds a metrics.csv; runs are grouped by env (from config.toml) and by their
directory name without its `-s<seed>` part (`otr-vector-s1` and `otr-vector-s2` form the group
`otr-vector`), and every `--every` steps the table shows the evaluation mean return (mean over the
group's seeds, with the per-seed values) at the last evaluation at or before that step; a run that
stopped before a step is left out there. `best` is the best evaluation of each run.
"""

import argparse
import csv
import os
import re
from collections import defaultdict


def read_run(d):
    with open(os.path.join(d, "config.toml")) as f:
        text = f.read()
    algo = re.search(r'^algo = "([^"]+)"', text, re.M).group(1)
    env = re.search(r'^env = "([^"]+)"', text, re.M).group(1)
    seed = re.search(r"^seed = (\d+)", text, re.M).group(1)
    with open(os.path.join(d, "metrics.csv")) as f:
        rows = [(int(r["step"]), float(r["eval_mean"]), float(r["log_std"]) if r["log_std"] not in ("", "NaN") else None)
                for r in csv.DictReader(f)]
    variant = re.sub(r"-s\d+", "", os.path.basename(os.path.normpath(d)), count=1)
    if not variant.startswith(algo):
        variant = f"{algo} ({variant})"
    return (variant, env), seed, rows


def at(rows, step):
    before = [r for r in rows if r[0] <= step]
    return before[-1] if before else None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--every", type=int, default=50000)
    a = ap.parse_args()
    groups = defaultdict(list)
    for d in a.runs:
        key, seed, rows = read_run(d)
        groups[key].append((seed, rows))
    last = max(r[0] for g in groups.values() for _, rows in g for r in rows[-1:])
    steps = list(range(a.every, last + a.every, a.every))
    print("| run | env | seeds | " + " | ".join(f"{s // 1000}k" for s in steps) + " | best |")
    print("| --- | --- | --- |" + " --- |" * (len(steps) + 1))
    for (algo, env), runs in sorted(groups.items()):
        cells = []
        for s in steps:
            vals = [at(rows, s) for _, rows in runs if rows and rows[-1][0] >= s]
            vals = [v for v in vals if v]
            if not vals:
                cells.append("-")
                continue
            mean = sum(v[1] for v in vals) / len(vals)
            cells.append(f"{mean:.0f} ({', '.join(f'{v[1]:.0f}' for v in vals)})")
        best = [max(r[1] for r in rows) for _, rows in runs if rows]
        cells.append(f"{sum(best) / len(best):.0f} ({', '.join(f'{b:.0f}' for b in best)})" if best else "-")
        seeds = ",".join(seed for seed, _ in runs)
        print(f"| {algo} | {env} | {seeds} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
