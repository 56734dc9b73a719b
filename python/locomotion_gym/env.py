"""``locomotion_gym.Env``: a ``gymnasium.Env`` over one Rust env."""

from __future__ import annotations

import json
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from locomotion_gym._core import RustEnv


class Env(gymnasium.Env, EzPickle):
    """One of the locomotion tasks, stepped in Rust with the GIL released.

    ``env_id`` is a Gymnasium id (``"Hopper-v4"``); the other keyword parameters are that
    id's (``ctrl_cost_weight=...``, ``physics="rapier"``). Spaces are Gymnasium's: the
    action box float32 from the actuators' ctrlrange, the observation box float64.
    ``render_mode="rgb_array"`` draws with the project's software renderer.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 125}

    def __init__(
        self,
        env_id: str = "Hopper-v4",
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        **kwargs: Any,
    ):
        EzPickle.__init__(self, env_id, render_mode, width, height, **kwargs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not one of {self.metadata['render_modes']}")
        try:
            kwargs_json = json.dumps(kwargs)
        except TypeError as e:
            raise ValueError(f"{env_id}: keyword parameters must be JSON values: {e}") from None
        self._env = RustEnv(env_id, kwargs_json)
        self.env_id = env_id
        self.render_mode = render_mode
        self.width, self.height = width, height
        low = np.asarray(self._env.action_low, dtype=np.float32)
        high = np.asarray(self._env.action_high, dtype=np.float32)
        self.action_space = spaces.Box(low=low, high=high, dtype=np.float32)
        n = self._env.obs_dim
        self.observation_space = spaces.Box(low=-np.inf, high=np.inf, shape=(n,), dtype=np.float64)
        self.frame_skip = self._env.frame_skip
        self.metadata = {**self.metadata, "render_fps": int(np.round(1.0 / self.dt))}

    # The Gymnasium API.
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None and seed < 0:
            raise ValueError(f"seed must be non-negative, not {seed}")
        obs, info = self._env.reset(seed)
        return obs, info

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"{self.env_id}: action of shape {a.shape}, the action space has {self.action_space.shape}")
        obs, reward, terminated, truncated, info = self._env.step(np.ascontiguousarray(a))
        return obs, reward, terminated, truncated, info

    def render(self):
        if self.render_mode == "rgb_array":
            return self._env.render(self.width, self.height)
        return None

    def close(self):
        pass

    # What Gymnasium's MujocoEnv offers a test.
    @property
    def dt(self) -> float:
        return self._env.dt

    @property
    def init_qpos(self) -> np.ndarray:
        return self._env.init_qpos

    @property
    def init_qvel(self) -> np.ndarray:
        return self._env.init_qvel

    @property
    def qpos(self) -> np.ndarray:
        return self._env.qpos

    @property
    def qvel(self) -> np.ndarray:
        return self._env.qvel

    @property
    def body_names(self) -> list[str]:
        return self._env.body_names

    @property
    def observation_structure(self) -> dict[str, int]:
        """The observation's parts and their lengths, in order (Gymnasium v5's attribute)."""
        return {name: length for name, _, length in self._env.observation_structure}

    def get_body_com(self, body_name: str) -> np.ndarray:
        return self._env.get_body_com(body_name)

    def state_vector(self) -> np.ndarray:
        return np.concatenate([self.qpos, self.qvel])

    def set_state(self, qpos, qvel) -> None:
        qpos = np.ascontiguousarray(qpos, dtype=np.float64)
        qvel = np.ascontiguousarray(qvel, dtype=np.float64)
        if qpos.shape != self.init_qpos.shape or qvel.shape != self.init_qvel.shape:
            raise ValueError(f"set_state: qpos {qpos.shape} and qvel {qvel.shape}, the model has "
                             f"{self.init_qpos.shape} and {self.init_qvel.shape}")
        self._env.set_state(qpos, qvel)

    def _get_obs(self) -> np.ndarray:
        return self._env.obs()
