"""Gymnasium's MuJoCo locomotion tasks on the project's pure-Rust simulator.

``import locomotion_gym`` registers every id under the namespace ``locomotion``:
``gymnasium.make("locomotion/Hopper-v4")`` (or ``"locomotion_gym:locomotion/Hopper-v4"``
without the import) and ``gymnasium.make_vec("locomotion/Hopper-v4", num_envs=64)``. Keyword parameters are Gymnasium's for that id, plus ``physics``
(``"mujoco"``, the default, or ``"rapier"``).
"""

from locomotion_gym._core import ENV_IDS
from locomotion_gym.env import Env
from locomotion_gym.vector import VectorEnv

__all__ = ["Env", "VectorEnv", "ENV_IDS", "register_envs"]


def register_envs() -> None:
    """Register every id as ``locomotion/<id>`` with Gymnasium (1000-step episodes), with
    ``VectorEnv`` as its vector entry point (``gymnasium.make_vec``)."""
    import gymnasium

    for env_id in ENV_IDS:
        name = f"locomotion/{env_id}"
        if name in gymnasium.registry:
            continue
        gymnasium.register(
            id=name,
            entry_point="locomotion_gym.env:Env",
            vector_entry_point="locomotion_gym.vector:VectorEnv",
            kwargs={"env_id": env_id},
            max_episode_steps=1000,
        )


register_envs()
