"""Shared helpers for the MuJoCo reference tools: env ids, versions, the compiled model of an env."""
import gymnasium as gym
import mujoco
import numpy as np

# Env id -> the name of our URDF/sidecar pair in assets/urdf.
ROBOT_FILES = {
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
