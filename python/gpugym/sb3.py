"""A gpugym batch as a Stable-Baselines3 ``VecEnv`` (needs ``pip install stable-baselines3``).

    from stable_baselines3 import PPO
    from gpugym.sb3 import Sb3VecEnv
    venv = Sb3VecEnv("cartpole", num_envs=8, seed=0)
    PPO("MlpPolicy", venv).learn(100_000)

SB3's conventions, as its ``DummyVecEnv`` keeps them: ``step_wait`` returns
``(obs, rewards, dones, infos)`` with ``dones = terminated | truncated`` and one info dict
per instance; where an instance finished, its info has ``terminal_observation`` (the
observation it ended with: the returned one already starts the next episode),
``TimeLimit.truncated`` (truncated and not terminated, what SB3 bootstraps on) and
``episode`` (``r``, ``l``, ``t``: what SB3's logger averages into ``ep_rew_mean``). Arrays
are copies: SB3 keeps observations across steps.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from gpugym.vector import GpugymVectorEnv


class Sb3VecEnv(VecEnv):
    """``Sb3VecEnv(env, num_envs, backend="auto", obs=None, seed=0, **params)``."""

    def __init__(self, env: str, num_envs: int, **kwargs: Any):
        self.gym = GpugymVectorEnv(env, num_envs=num_envs, copy=True, **kwargs)
        super().__init__(num_envs, self.gym.single_observation_space, self.gym.single_action_space)
        self._actions: np.ndarray | None = None
        self._t0 = time.time()

    def reset(self):
        seed = self._seeds[0]
        obs, _ = self.gym.reset(seed=seed)
        self._reset_seeds()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rewards, terminated, truncated, info = self.gym.step(self._actions)
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if info:
            now = round(time.time() - self._t0, 6)
            ep = info["episode"]
            for i in np.flatnonzero(dones):
                infos[i] = {
                    "terminal_observation": info["final_obs"][i],
                    "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                    "episode": {"r": float(ep["r"][i]), "l": int(ep["l"][i]), "t": now},
                }
        return obs, rewards, dones, infos

    def close(self) -> None:
        self.gym.close()

    def get_images(self):
        frames = self.gym.frames()
        return [np.repeat(f[..., None], 3, axis=-1) for f in frames]

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.gym, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(f"set_attr({attr_name!r}): a gpugym batch's instances have no attributes of their own")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        raise AttributeError(f"env_method({method_name!r}): a gpugym batch's instances have no methods of their own")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
