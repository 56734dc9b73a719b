"""Stable-Baselines3 SAC on ``locomotion/Hopper-v4``, as one trains it on Gymnasium's Hopper-v4:
only the id differs (``--reference`` trains on Gymnasium's own env for the comparison).

    pip install ./python stable-baselines3 torch
    python python/examples/sb3_sac.py --steps 100000 --seed 1 --out runs/sb3-sac-locomotion.csv
    python python/examples/sb3_sac.py --steps 100000 --seed 1 --reference --out runs/sb3-sac-gymnasium.csv

Writes the evaluation curve (step, mean return of 10 deterministic episodes) as CSV, a row at a
time, so a stopped run keeps the curve so far.
"""

import argparse
import csv

import gymnasium as gym
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy

import locomotion_gym  # noqa: F401  (registers locomotion/<id>)


class Curve(BaseCallback):
    """Every ``every`` steps, the mean return of 10 deterministic episodes on a separate env."""

    def __init__(self, env_id, every, out):
        super().__init__()
        self.eval_env, self.every, self.out = gym.make(env_id), every, out
        self.writer = csv.writer(out)
        self.writer.writerow(["step", "eval_mean"])

    def _on_step(self):
        if self.num_timesteps % self.every == 0:
            mean, _ = evaluate_policy(self.model, self.eval_env, n_eval_episodes=10, deterministic=True)
            self.writer.writerow([self.num_timesteps, mean])
            self.out.flush()
            print(f"{self.num_timesteps} {mean:.1f}", flush=True)
        return True


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--reference", action="store_true", help="Gymnasium's own Hopper-v4 (needs mujoco)")
    p.add_argument("--out", default="sb3-sac.csv")
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    args = p.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    env_id = "Hopper-v4" if args.reference else "locomotion/Hopper-v4"
    model = SAC("MlpPolicy", gym.make(env_id), seed=args.seed, verbose=0)
    with open(args.out, "w", newline="") as out:
        model.learn(total_timesteps=args.steps, callback=Curve(env_id, 5000, out))


if __name__ == "__main__":
    main()
