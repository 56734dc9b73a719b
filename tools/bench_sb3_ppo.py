"""Stable-Baselines3 PPO on Gymnasium's Hopper-v4 with the settings of our `--algo ppo`, for
comparing speed with `rl bench update --algo ppo --env Hopper-v4 --json`.

  python tools/bench_sb3_ppo.py [--epochs 3] [--seed 0] [--threads N]

Settings (Spinning Up's PPO defaults, as ours): one env, n_steps 4000 per epoch, full-batch
updates (batch_size 4000) for n_epochs 80, gamma 0.99, gae_lambda 0.97, clip_range 0.2,
learning_rate 3e-4, target_kl 0.01, 256x256 ReLU networks for pi and vf (separate), log-std
initialised at -0.5, PyTorch's default initialisation (ortho_init off), no gradient clipping,
no entropy bonus; torch threads = all cores (torch.set_num_threads(os.cpu_count())), as ours,
unless --threads is given. (On a loaded machine, all-core torch can spend most of the rollout in
its threaded one-row policy forwards; --threads 1 shows that cost.)

One warm-up epoch, then `--epochs` timed epochs (rollout plus update, as ours times them);
prints one JSON line with env_steps_per_s (epochs * 4000 / seconds) and updates_per_s (epochs
per second).

Differences from Spinning Up (and our implementation) that remain:
- SB3 uses one optimiser and one learning rate (3e-4 here) for the policy and the value function,
  minimising pi_loss + vf_coef * v_loss in each of the n_epochs steps; Spinning Up has separate
  Adam optimisers, pi_lr 3e-4 for up to 80 policy steps and vf_lr 1e-3 for 80 value steps.
- SB3's target_kl early stop ends the whole update (policy and value), ours only the policy steps
  (the 80 value steps always run), so SB3 may do less value work per epoch.
- SB3 computes the early-stop KL with the (r - 1) - log r estimator, Spinning Up with
  mean(log pi_old - log pi).
"""

import argparse
import json
import os
import time


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=os.cpu_count(), help="torch threads (default: all cores)")
    a = ap.parse_args()

    import gymnasium as gym
    import stable_baselines3
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(a.threads)
    n_steps = 4000
    env = gym.make("Hopper-v4")
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=n_steps,
        batch_size=n_steps,
        n_epochs=80,
        gamma=0.99,
        gae_lambda=0.97,
        clip_range=0.2,
        learning_rate=3e-4,
        target_kl=0.01,
        ent_coef=0.0,
        max_grad_norm=float("inf"),
        policy_kwargs={
            "net_arch": {"pi": [256, 256], "vf": [256, 256]},
            "activation_fn": torch.nn.ReLU,
            "log_std_init": -0.5,
            "ortho_init": False,
        },
        seed=a.seed,
        verbose=0,
        device="cpu",
    )
    model.learn(total_timesteps=n_steps)
    t0 = time.perf_counter()
    model.learn(total_timesteps=a.epochs * n_steps, reset_num_timesteps=False)
    secs = time.perf_counter() - t0
    print(
        json.dumps(
            {
                "impl": "sb3",
                "algo": "ppo",
                "env": "Hopper-v4",
                "env_steps_per_s": a.epochs * n_steps / secs,
                "updates_per_s": a.epochs / secs,
                "epochs": a.epochs,
                "steps_per_epoch": n_steps,
                "seconds": secs,
                "sb3": stable_baselines3.__version__,
                "torch": torch.__version__,
                "threads": torch.get_num_threads(),
            }
        )
    )


if __name__ == "__main__":
    main()
