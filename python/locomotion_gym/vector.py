"""``locomotion_gym.VectorEnv``: a ``gymnasium.vector.VectorEnv`` over robots' ``VecEnv``."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector import VectorEnv as GymVectorEnv
from gymnasium.vector.utils import batch_space

from locomotion_gym._core import RustVecEnv


class VectorEnv(GymVectorEnv):
    """``num_envs`` instances of one task, stepped on Rust threads with the GIL released.

    Autoreset is Gymnasium 1.x's next-step mode by default (``autoreset_mode`` may be
    ``AutoresetMode.SAME_STEP``: then ``infos["final_obs"]`` and ``infos["final_info"]`` hold
    the ended episodes' last observations and infos; the top-level infos of those instances are
    their last step's, not the reset's). ``reset(seed=s)`` seeds instance i with ``s + i``;
    ``reset(options={"reset_mask": mask})`` resets the masked instances only. Infos are dicts of
    arrays with ``_key`` masks, as Gymnasium's own vector envs give them.
    """

    def __init__(
        self,
        env_id: str = "Hopper-v4",
        num_envs: int = 1,
        threads: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **kwargs: Any,
    ):
        mode = AutoresetMode(autoreset_mode)
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode {mode} is not supported (next_step, same_step)")
        kwargs.pop("render_mode", None)
        # gymnasium.make_vec passes the spec's episode length; the Rust envs hold it themselves.
        limit = kwargs.pop("max_episode_steps", None)
        rust_mode = "next_step" if mode == AutoresetMode.NEXT_STEP else "same_step"
        try:
            kwargs_json = json.dumps(kwargs)
        except TypeError as e:
            raise ValueError(f"{env_id}: keyword parameters must be JSON values: {e}") from None
        self._venv = RustVecEnv(env_id, kwargs_json, num_envs, threads, rust_mode)
        if limit is not None and limit != 1000:
            raise ValueError(f"{env_id}: max_episode_steps={limit}: the envs' episodes are 1000 steps")
        self.env_id = env_id
        self.num_envs = num_envs
        self.metadata = {"autoreset_mode": mode, "render_modes": []}
        self.render_mode = None
        low = np.asarray(self._venv.action_low, dtype=np.float32)
        high = np.asarray(self._venv.action_high, dtype=np.float32)
        self.single_action_space = spaces.Box(low=low, high=high, dtype=np.float32)
        n = self._venv.obs_dim
        self.single_observation_space = spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed must be an int (instance i gets seed + i) or None, not {seed!r}")
        if seed is not None and seed < 0:
            raise ValueError(f"seed must be non-negative, not {seed}")
        mask = None if options is None else options.get("reset_mask")
        if mask is not None:
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != (self.num_envs,):
                raise ValueError(f"reset_mask of shape {mask.shape}, expected ({self.num_envs},)")
            mask = mask.tolist()
        self._np_random_seed = seed
        return self._venv.reset(seed, mask)

    def step(self, actions):
        a = np.ascontiguousarray(actions, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions of shape {a.shape}, the batch is {self.action_space.shape}")
        obs, rewards, terminated, truncated, infos, finals = self._venv.step(a)
        if finals is not None:
            final_obs, done = finals
            if done.any():
                objs = np.empty(self.num_envs, dtype=object)
                for i in np.flatnonzero(done):
                    objs[i] = final_obs[i]
                final_info = {k: v for k, v in infos.items()}
                for k, v in final_info.items():
                    if k.startswith("_"):
                        final_info[k] = v & done
                infos["final_obs"], infos["_final_obs"] = objs, done
                infos["final_info"], infos["_final_info"] = final_info, done
        return obs, rewards, terminated, truncated, infos

    @property
    def dt(self) -> float:
        return self._venv.dt

    def close_extras(self, **kwargs: Any):
        pass
