"""The spread of an otr run's policy in every state of its replay buffer.

  python tools/otr_state_log_std.py RUN_DIR|CHECKPOINT_DIR [...]

metrics.csv's `log_std` is the mean over a batch, and `log_std_at_min` counts only outputs at the
floor (`otr.log_std_min`, -20 by default): neither shows a few states whose spread has collapsed
far below the rest. This reads RUN_DIR/checkpoint, or a checkpoint directory itself such as a
kept RUN_DIR/checkpoints/STEP (`checkpoint_keep_every`) (learner.safetensors: the policy network with
its state-dependent log-std head; buffer.bin: the stored observations, in the layout of
`ReplayBuffer::to_bytes` in rl/src/data/replay.rs) and prints, over every stored state, the
quantiles of the head's log-std before its clamp, the number of states with a coordinate below
-5 and -10 or at the floor, and the buffer positions (write order) of the lowest ones.
Only otr runs with `log_std = "state"`, a ReLU MLP and `normalize_obs = false` are read.
"""

import argparse
import os
import struct
import tomllib

import numpy as np

from run_policy_mujoco import read_tensors


def buffer_obs(path):
    """The stored observations of every ring of buffer.bin, oldest first, and (obs, act) dims."""
    b = open(path, "rb").read()
    pos = 0

    def u64():
        nonlocal pos
        pos += 8
        return struct.unpack_from("<Q", b, pos - 8)[0]

    def f32s(n):
        nonlocal pos
        pos += 4 * n
        return np.frombuffer(b, dtype="<f4", count=n, offset=pos - 4 * n)

    obs_dim, act_dim, _per_ring, rings = u64(), u64(), u64(), u64()
    out = []
    for _ in range(rings):
        head, length, stored = u64(), u64(), u64()
        obs = f32s(stored * obs_dim).reshape(stored, obs_dim)
        f32s(stored * act_dim), f32s(stored), f32s(obs_dim)  # actions, rewards, pending next obs
        pos += stored  # flags
        for _ in range(u64()):  # final observations of ended episodes
            u64(), f32s(obs_dim)
        # Slots [head, stored) are older than [0, head) once the ring has wrapped.
        out.append(np.concatenate([obs[head:length], obs[:head]]) if length == stored and head else obs[:length])
    if pos != len(b):
        raise SystemExit(f"{path}: {len(b) - pos} trailing bytes: not a replay buffer of this layout")
    return np.concatenate(out), obs_dim, act_dim


def locate(path):
    """(run directory, checkpoint directory) of a run directory or a checkpoint directory in one."""
    if not os.path.isfile(os.path.join(path, "state.json")):
        return path, os.path.join(path, "checkpoint")
    parent = os.path.dirname(os.path.abspath(path))
    run = os.path.dirname(parent) if os.path.basename(parent) == "checkpoints" else parent
    return run, path


def head_log_std(path):
    run, ckpt = locate(path)
    cfg = tomllib.load(open(os.path.join(run, "config.toml"), "rb"))
    otr = cfg.get("otr", {})
    if cfg.get("algo") != "otr" or otr.get("log_std", "state") != "state":
        raise SystemExit(f"{run}: not an otr run with a state-dependent log-std head")
    if otr.get("normalize_obs", False) or otr.get("activation", "relu") != "relu":
        raise SystemExit(f"{run}: only ReLU policies on raw observations are read")
    params = read_tensors(os.path.join(ckpt, "learner.safetensors"))[0]["policy.net.params"]
    obs, obs_dim, act_dim = buffer_obs(os.path.join(ckpt, "buffer.bin"))
    sizes = [obs_dim, *otr.get("hidden", [256, 256]), 2 * act_dim]
    x, off = obs, 0
    for i, (fan_in, fan_out) in enumerate(zip(sizes, sizes[1:])):
        w = params[off:off + fan_in * fan_out].reshape(fan_out, fan_in)
        off += fan_in * fan_out
        x = x @ w.T + params[off:off + fan_out]
        off += fan_out
        if i < len(sizes) - 2:
            x = np.maximum(x, 0)
    if off != len(params):
        raise SystemExit(f"{run}: {len(params)} policy parameters, not the {off} of layers {sizes}")
    return x[:, act_dim:], otr.get("log_std_min", -20.0)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+")
    args = p.parse_args()
    for run in args.runs:
        ls, floor = head_log_std(run)
        low = ls.min(axis=1)
        q = np.quantile(ls, [0, 1e-4, 1e-3, 1e-2, 0.5, 0.99, 1])
        print(f"{run}: {len(ls)} states; log-std quantiles 0 / 1e-4 / 1e-3 / 1e-2 / 0.5 / 0.99 / 1: "
              + " / ".join(f"{v:.2f}" for v in q))
        print(f"  states with a coordinate < -5: {np.sum(low < -5)}, < -10: {np.sum(low < -10)}, "
              f"at or below the floor {floor:g}: {np.sum(low <= floor)}; lowest at buffer positions "
              + ", ".join(str(i) for i in np.argsort(low)[:8]))


if __name__ == "__main__":
    main()
