"""The learner's update speed against PyTorch, side by side on this machine.

  python tools/bench_torch.py otr [--advantage-q min|q1] [--updates 50]
      A PyTorch version of the paper's update (the same as `rl bench update --algo otr`): twin Q
      networks 256x256, B = 256 replay states, N = 50 actions per state from the current policy,
      advantages from the critics on the B*N rows under no_grad, C from a window of 200, target
      ratios, the policy gradient of eq. (21), Adam lr 1e-3, Polyak 0.995; one Gymnasium
      Hopper-v4 env step per update, like ours.
  python tools/bench_torch.py sac [--steps 2000] [--trained 1100] [--save DIR | --load DIR]
      Stable-Baselines3 SAC (256x256, batch 256, one gradient step per env step) on Gymnasium's
      Hopper-v4: env steps per second once learning has started, or after --trained steps of
      learning (--save keeps that state, --load times from it again: compare with
      `rl bench update --run RUN` at a checkpoint of the same step).
  python tools/bench_torch.py compare [--rl target/release/rl]
      Both of the above and `rl bench update --json` for otr (min and q1) and sac, interleaved,
      printing the ratios (ours / PyTorch) as a Markdown table.

torch threads: all cores (torch.set_num_threads(os.cpu_count())), as ours, or BENCH_TORCH_THREADS. Versions: tools/requirements-bench.txt
(pip install -r tools/requirements-bench.txt).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def torch_setup():
    import torch

    torch.set_num_threads(int(os.environ.get("BENCH_TORCH_THREADS", os.cpu_count())))
    return torch


def mlp(torch, sizes):
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(torch.nn.Linear(sizes[i], sizes[i + 1]))
        if i + 2 < len(sizes):
            layers.append(torch.nn.ReLU())
    return torch.nn.Sequential(*layers)


def bench_otr(updates=50, advantage_q="min", b=256, n=50, window=200, gamma=0.99):
    torch = torch_setup()
    import gymnasium as gym

    env = gym.make("Hopper-v4")
    od, ad = env.observation_space.shape[0], env.action_space.shape[0]
    low = torch.tensor(env.action_space.low)
    high = torch.tensor(env.action_space.high)
    pi = mlp(torch, [od, 256, 256, 2 * ad])
    qs = [mlp(torch, [od + ad, 256, 256, 1]) for _ in range(2)]
    targets = [mlp(torch, [od + ad, 256, 256, 1]) for _ in range(2)]
    for q, t in zip(qs, targets):
        t.load_state_dict(q.state_dict())
    pi_opt = torch.optim.Adam(pi.parameters(), lr=1e-3)
    q_opt = torch.optim.Adam([p for q in qs for p in q.parameters()], lr=1e-3)
    # A replay buffer of random transitions (the update's cost does not depend on their values).
    cap = 5000
    rng = np.random.default_rng(0)
    buf = {
        "obs": torch.tensor(rng.normal(size=(cap, od)), dtype=torch.float32),
        "act": torch.tensor(rng.uniform(-1, 1, size=(cap, ad)), dtype=torch.float32),
        "rew": torch.tensor(rng.normal(size=cap), dtype=torch.float32),
        "next": torch.tensor(rng.normal(size=(cap, od)), dtype=torch.float32),
        "done": torch.zeros(cap),
    }
    c_window = []
    half_log_2pi = 0.5 * np.log(2 * np.pi)
    log_scale = torch.log((high - low) / 2).sum()

    def dist(obs):
        out = pi(obs)
        mu, log_std = out[:, :ad], out[:, ad:].clamp(-20, 2)
        return mu, log_std

    def squash(u):
        return low + (high - low) * (torch.tanh(u) + 1) / 2

    def log_prob(mu, log_std, u):
        eps = (u - mu) / log_std.exp()
        log1m_tanh2 = 2 * (np.log(2) - u - torch.nn.functional.softplus(-2 * u))
        return (-0.5 * eps**2 - log_std - half_log_2pi - log1m_tanh2).sum(-1) - log_scale

    obs, _ = env.reset(seed=0)

    def one_update():
        nonlocal obs
        with torch.no_grad():
            mu, ls = dist(torch.tensor(obs, dtype=torch.float32)[None])
            a = squash(mu + ls.exp() * torch.randn_like(mu))[0].numpy()
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            obs, _ = env.reset()
        idx = torch.randint(0, cap, (b,))
        o, act, r, o2, d = (buf[k][idx] for k in ("obs", "act", "rew", "next", "done"))
        # Critics (eqs. 25-27).
        with torch.no_grad():
            mu2, ls2 = dist(o2)
            a2 = squash(mu2 + ls2.exp() * torch.randn_like(mu2))
            x2 = torch.cat([o2, a2], 1)
            y = r + gamma * (1 - d) * torch.min(targets[0](x2), targets[1](x2))[:, 0]
        x = torch.cat([o, act], 1)
        q_loss = sum(0.5 * ((q(x)[:, 0] - y) ** 2).mean() for q in qs)
        q_opt.zero_grad()
        q_loss.backward()
        q_opt.step()
        with torch.no_grad():
            for q, t in zip(qs, targets):
                for p, pt in zip(q.parameters(), t.parameters()):
                    pt.mul_(0.995).add_(p, alpha=0.005)
        # Policy (eqs. 21-24, 28-29): N actions per state, advantages on the B*N rows.
        mu, ls = dist(o)
        with torch.no_grad():
            u = mu[:, None, :] + ls.exp()[:, None, :] * torch.randn(b, n, ad)
            a_n = squash(u)
            x_n = torch.cat([o[:, None, :].expand(b, n, od), a_n], 2).reshape(b * n, od + ad)
            q_n = qs[0](x_n)
            if advantage_q == "min":
                q_n = torch.min(q_n, qs[1](x_n))
            q_n = q_n.reshape(b, n)
            adv = q_n - q_n.mean(1, keepdim=True)
            c_window.append(gamma**2 * adv.abs().max().item() / (1 - gamma) ** 2)
            del c_window[:-window]
            c = max(max(c_window), 1e-12)
            r_hat = torch.softmax(adv / c, 1) * n
        logp = log_prob(mu[:, None, :], ls[:, None, :], u)
        pi_loss = -((r_hat - 1) * logp).sum(1).mean()
        pi_opt.zero_grad()
        pi_loss.backward()
        pi_opt.step()

    for _ in range(10):
        one_update()
    t0 = time.perf_counter()
    for _ in range(updates):
        one_update()
    secs = time.perf_counter() - t0
    return {"impl": "pytorch", "algo": "otr", "advantage_q": advantage_q, "updates_per_s": updates / secs,
            "torch": torch.__version__, "threads": torch.get_num_threads()}


def bench_sac(steps=2000, trained=1100, save=None, load=None):
    """SB3 SAC's env steps per second over `steps` steps (one gradient step each), timed after
    `trained` steps of learning (1000 random, then one update per step), or after loading a model
    and replay buffer that `save` wrote (a run trained once, timed several times)."""
    torch = torch_setup()
    import gymnasium as gym
    import stable_baselines3
    from stable_baselines3 import SAC

    env = gym.make("Hopper-v4")
    if load:
        model = SAC.load(os.path.join(load, "model"), env=env, device="cpu")
        model.load_replay_buffer(os.path.join(load, "buffer"))
        with open(os.path.join(load, "trained.json")) as f:
            trained = json.load(f)["trained"]
    else:
        model = SAC("MlpPolicy", env, learning_starts=1000, batch_size=256, train_freq=1, gradient_steps=1,
                    policy_kwargs={"net_arch": [256, 256]}, seed=0, verbose=0, device="cpu")
        model.learn(total_timesteps=trained)
        if save:
            os.makedirs(save, exist_ok=True)
            model.save(os.path.join(save, "model"))
            model.save_replay_buffer(os.path.join(save, "buffer"))
            with open(os.path.join(save, "trained.json"), "w") as f:
                json.dump({"trained": trained}, f)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    secs = time.perf_counter() - t0

    return {"impl": "sb3", "algo": "sac", "env_steps_per_s": steps / secs, "trained_steps": trained,
            "sb3": stable_baselines3.__version__, "torch": torch.__version__, "threads": torch.get_num_threads()}


def rl_bench(rl, algo, advantage_q=None, updates=50):
    args = [rl, "bench", "update", "--algo", algo, "--env", "Hopper-v4", "--updates", str(updates), "--json"]
    if advantage_q:
        f = tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False)
        f.write(f'[otr]\nadvantage_q = "{advantage_q}"\n')
        f.close()
        args += ["--config", f.name]
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def compare(rl, repeats):
    rows = {"otr (advantage min)": [], "otr (advantage q1)": [], "sac": []}
    for _ in range(repeats):
        for q in ("min", "q1"):
            ours = rl_bench(rl, "otr", q)["updates_per_s"]
            theirs = bench_otr(advantage_q=q)["updates_per_s"]
            rows[f"otr (advantage {q})"].append((ours, theirs))
        ours = rl_bench(rl, "sac", updates=1000)["updates_per_s"]
        theirs = bench_sac()["env_steps_per_s"]
        rows["sac"].append((ours, theirs))
    print("| update (Hopper-v4, 256x256, batch 256) | ours /s | PyTorch /s | ratio |")
    print("| --- | --- | --- | --- |")
    for name, pairs in rows.items():
        ours = np.median([p[0] for p in pairs])
        theirs = np.median([p[1] for p in pairs])
        ref = "SB3 SAC env steps" if name == "sac" else "PyTorch updates"
        print(f"| {name} ({ref}) | {ours:.1f} | {theirs:.1f} | {ours / theirs:.2f}x |")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    o = sub.add_parser("otr")
    o.add_argument("--advantage-q", default="min", choices=["min", "q1"])
    o.add_argument("--updates", type=int, default=50)
    s = sub.add_parser("sac")
    s.add_argument("--steps", type=int, default=2000)
    s.add_argument("--trained", type=int, default=1100, help="env steps of learning before the timed ones")
    s.add_argument("--save", help="write the trained model and replay buffer here (for --load)")
    s.add_argument("--load", help="time from a model and buffer that --save wrote instead of training")
    c = sub.add_parser("compare")
    c.add_argument("--rl", default="target/release/rl")
    c.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    if a.cmd == "otr":
        print(json.dumps(bench_otr(a.updates, a.advantage_q)))
    elif a.cmd == "sac":
        print(json.dumps(bench_sac(a.steps, a.trained, a.save, a.load)))
    else:
        if not os.path.exists(a.rl):
            sys.exit(f"{a.rl}: build it first with cargo build --release -p rl")
        compare(a.rl, a.repeats)


if __name__ == "__main__":
    main()
