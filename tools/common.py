"""Shared helpers for the MuJoCo reference tools: env ids, versions, the compiled model of an env."""
import gymnasium as gym
import mujoco
import numpy as np

# Env id -> the name of our URDF/sidecar pair in assets/urdf.
ROBOT_FILES = {
    "Swimmer-v4": "swimmer", "Swimmer-v5": "swimmer",
    "Walker2d-v4": "walker2d", "Walker2d-v5": "walker2d_v5",
    "HalfCheetah-v4": "half_cheetah", "HalfCheetah-v5": "half_cheetah",
    "Ant-v4": "ant", "Ant-v5": "ant",
    "Humanoid-v4": "humanoid", "Humanoid-v5": "humanoid",
    "InvertedPendulum-v4": "inverted_pendulum", "InvertedPendulum-v5": "inverted_pendulum",
    "Hopper-v4": "hopper",
    "Hopper-v5": "hopper",
}


def versions():
    return {"mujoco": mujoco.__version__, "gymnasium": gym.__version__, "numpy": np.__version__}


def make(env_id, **kwargs):
    env = gym.make(env_id, **kwargs)
    return env, env.unwrapped


def floats(a):
    return [float(x) for x in np.asarray(a).ravel()]


def version_text():
    return ", ".join(f"{k} {v}" for k, v in versions().items())
