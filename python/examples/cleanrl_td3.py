"""A CleanRL-style script (one file, the update in view) that trains TD3 on
``gymnasium.make_vec("locomotion/Hopper-v4")``: the vector env steps on Rust threads, next-step
autoreset as Gymnasium 1.x gives it (a step that only resets is not stored).

    pip install ./python torch
    python python/examples/cleanrl_td3.py --steps 100000 --seed 1
    python python/examples/cleanrl_td3.py --steps 100000 --seed 1 --reference   # Gymnasium's own env
"""

import argparse

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

import locomotion_gym  # noqa: F401


def mlp(i, o, out=nn.Identity):
    return nn.Sequential(nn.Linear(i, 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(), nn.Linear(256, o), out())


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--env-id", default="Hopper-v4")
    p.add_argument("--reference", action="store_true", help="Gymnasium's own env of the id (needs mujoco)")
    p.add_argument("--steps", type=int, default=100_000)
    p.add_argument("--num-envs", type=int, default=1)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--learning-starts", type=int, default=25_000)
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--tau", type=float, default=0.005)
    p.add_argument("--policy-noise", type=float, default=0.2)
    p.add_argument("--noise-clip", type=float, default=0.5)
    p.add_argument("--exploration-noise", type=float, default=0.1)
    p.add_argument("--policy-frequency", type=int, default=2)
    args = p.parse_args()
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    env_id = args.env_id if args.reference else f"locomotion/{args.env_id}"
    envs = gym.make_vec(env_id, num_envs=args.num_envs, vectorization_mode="sync" if args.reference else None)
    od, ad = envs.single_observation_space.shape[0], envs.single_action_space.shape[0]
    high = torch.tensor(envs.single_action_space.high)
    actor, critic1, critic2 = mlp(od, ad, nn.Tanh), mlp(od + ad, 1), mlp(od + ad, 1)
    actor_t, critic1_t, critic2_t = mlp(od, ad, nn.Tanh), mlp(od + ad, 1), mlp(od + ad, 1)
    for t, s in ((actor_t, actor), (critic1_t, critic1), (critic2_t, critic2)):
        t.load_state_dict(s.state_dict())
    q_opt = torch.optim.Adam(list(critic1.parameters()) + list(critic2.parameters()), lr=3e-4)
    pi_opt = torch.optim.Adam(actor.parameters(), lr=3e-4)
    n = args.steps
    buf = {k: np.zeros((n, d), np.float32) for k, d in (("o", od), ("a", ad), ("o2", od), ("r", 1), ("d", 1))}
    size, returns, ep_ret = 0, [], np.zeros(args.num_envs)
    obs, _ = envs.reset(seed=args.seed)
    resetting = np.zeros(args.num_envs, bool)
    for step in range(0, n, args.num_envs):
        if step < args.learning_starts:
            act = rng.uniform(-1, 1, (args.num_envs, ad)) * high.numpy()
        else:
            with torch.no_grad():
                act = actor(torch.tensor(obs, dtype=torch.float32)).numpy() * high.numpy()
            act = np.clip(act + rng.normal(0, args.exploration_noise, act.shape) * high.numpy(), -high.numpy(), high.numpy())
        obs2, rew, term, trunc, _ = envs.step(act)
        for i in range(args.num_envs):
            if resetting[i]:  # next-step autoreset: this step only reset env i
                continue
            if size < n:
                buf["o"][size], buf["a"][size], buf["o2"][size] = obs[i], act[i], obs2[i]
                buf["r"][size], buf["d"][size] = rew[i], term[i]
                size += 1
            ep_ret[i] += rew[i]
            if term[i] or trunc[i]:
                returns.append(ep_ret[i])
                ep_ret[i] = 0.0
        resetting = term | trunc
        obs = obs2
        if step >= args.learning_starts and size >= args.batch_size:
            idx = rng.integers(0, size, args.batch_size)
            o, a, o2, r, d = (torch.tensor(buf[k][idx]) for k in ("o", "a", "o2", "r", "d"))
            with torch.no_grad():
                noise = (torch.randn_like(a) * args.policy_noise).clamp(-args.noise_clip, args.noise_clip) * high
                a2 = (actor_t(o2) * high + noise).clamp(-high, high)
                x2 = torch.cat([o2, a2], 1)
                y = r + args.gamma * (1 - d) * torch.min(critic1_t(x2), critic2_t(x2))
            x = torch.cat([o, a], 1)
            q_loss = F.mse_loss(critic1(x), y) + F.mse_loss(critic2(x), y)
            q_opt.zero_grad()
            q_loss.backward()
            q_opt.step()
            if step % args.policy_frequency == 0:
                pi_loss = -critic1(torch.cat([o, actor(o) * high], 1)).mean()
                pi_opt.zero_grad()
                pi_loss.backward()
                pi_opt.step()
                for t, s in ((actor_t, actor), (critic1_t, critic1), (critic2_t, critic2)):
                    for tp, sp in zip(t.parameters(), s.parameters()):
                        tp.data.mul_(1 - args.tau).add_(args.tau * sp.data)
        if step % 5000 < args.num_envs and returns:
            print(f"step {step} mean return of the last 10 episodes {np.mean(returns[-10:]):.1f}", flush=True)


if __name__ == "__main__":
    main()
