"""Score exported policies on both of our engines and in real MuJoCo: the sim-to-sim table.

For each policy file: `rl eval --policy FILE --env ID --json` on the MuJoCo engine (the default),
the same with `--kwargs '{"physics":"rapier"}'`, and, where mujoco and gymnasium import (the venv
of tools/requirements.txt), the policy in real MuJoCo through Gymnasium (run_policy_mujoco.py).
Each is the mean return over the same episode seeds (`--seed` + episode). Prints a Markdown table
with each score's ratio to the engine the policy was trained on (`--trained-on`, default mujoco).
Needs a release build of `rl` (cargo build --release -p rl).

Usage: python tools/sim_to_sim.py --env Hopper-v4 results/hopper-v4/otr-tr-s1/best.safetensors [...]
       [--episodes 10] [--seed 0] [--trained-on mujoco|rapier] [--json] [--rl PATH]
(--rl: another build of `rl`, e.g. one against a patched rapier, for both engines' scores)
"""
import argparse
import json
import os
import subprocess
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
RL = os.path.join(ROOT, "target", "release", "rl")


def ours(rl, policy, env_id, episodes, seed, kwargs):
    cmd = [rl, "eval", "--policy", policy, "--env", env_id, "--episodes", str(episodes), "--seed", str(seed),
           "--kwargs", json.dumps(kwargs), "--json"]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(out.stdout)["mean_return"]


def real_mujoco(policy, env_id, episodes, seed):
    try:
        from run_policy_mujoco import episode_returns
    except ImportError as e:
        print(f"real MuJoCo skipped: {e}", file=sys.stderr)
        return None
    returns = episode_returns(policy, env_id, episodes, seed)
    return sum(returns) / len(returns)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("policies", nargs="+")
    ap.add_argument("--env", required=True)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trained-on", choices=["mujoco", "rapier"], default="mujoco")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--rl", default=RL, help="the rl binary (default: target/release/rl)")
    a = ap.parse_args()
    rows = []
    for p in a.policies:
        mj = ours(a.rl, p, a.env, a.episodes, a.seed, {})
        rp = ours(a.rl, p, a.env, a.episodes, a.seed, {"physics": "rapier"})
        real = real_mujoco(p, a.env, a.episodes, a.seed)
        rows.append({"policy": p, "env": a.env, "mujoco_engine": mj, "rapier_engine": rp, "real_mujoco": real})
    if a.json:
        for r in rows:
            print(json.dumps(r))
        return
    base = "mujoco_engine" if a.trained_on == "mujoco" else "rapier_engine"
    ratio = lambda x, b: "-" if x is None else f"{x:,.0f} ({x / b:.2f}x)" if b else f"{x:,.0f}"
    print(f"| policy ({a.env}, trained on the {a.trained_on} engine) | MuJoCo engine | rapier engine | real MuJoCo |")
    print("|---|---:|---:|---:|")
    for r in rows:
        b = r[base]
        print(f"| {r['policy']} | {ratio(r['mujoco_engine'], b)} | {ratio(r['rapier_engine'], b)} | {ratio(r['real_mujoco'], b)} |")


if __name__ == "__main__":
    main()
