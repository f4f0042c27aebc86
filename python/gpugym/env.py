"""One gpugym instance as a plain ``gymnasium.Env`` (``gym.make("gpugym/CartPole-v1")``).

It is a batch of one: a step that ends the episode returns the observation the episode
ended with (the batch has already started the next one, which ``reset()`` replaces), and
every array it returns is a copy.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from gpugym._gpugym import Batch
from gpugym.spaces import single_spaces
from gpugym.vector import _UINT32, check_seed, options_json


class GpugymEnv(gymnasium.Env):
    """``GpugymEnv("cartpole", backend="cpu", obs=None, seed=None, preset=None,
    action_repeat=None, render_mode=None, **params)``."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        env: str,
        *,
        backend: str = "cpu",
        obs: str | None = None,
        seed: int | None = None,
        preset: str | None = None,
        action_repeat: int | None = None,
        render_mode: str | None = None,
        **params: Any,
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: {render_mode!r}; expected None or 'rgb_array'")
        self._seed = check_seed(seed)
        self._batch = Batch(env, 1, self._seed or 0, backend, obs, preset, action_repeat, params)
        self.render_mode = render_mode
        self.observation_space, self.action_space = single_spaces(self._batch)
        self.metric_name = self._batch.metric_name
        self._pixels = self._batch.obs_mode != "state"
        self._hybrid = self._batch.obs_mode == "pixels+state"
        self._discrete = self._batch.action_space[0] == "discrete"
        self._done = True

    def _obs(self):
        if self._hybrid:
            return {"pixels": self._batch.pixels()[0].copy(), "state": self._batch.obs()[0].copy()}
        return (self._batch.pixels() if self._pixels else self._batch.obs())[0].copy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start a new episode. ``options`` gives some of the reset's draws, where the env
        takes them (``lunar_lander``: Gymnasium's ``heights`` and ``initial_force``), so that
        an episode of the original can be played here too; the other draws are gpugym's."""
        seed = check_seed(seed)
        super().reset(seed=seed if seed is not None else self._seed)
        self._seed = None
        # Every reset starts a new episode: its key comes from np_random (seeded above).
        key = int(self.np_random.integers(0, _UINT32))
        if options:
            self._batch.reset_options(options_json(options), key)
        else:
            self._batch.reset(key)
        self._done = False
        return self._obs(), {}

    def step(self, action):
        if self._done:
            raise RuntimeError("step() after the episode ended (or before the first reset): call reset()")
        if self._discrete:
            a = np.asarray([action], dtype=np.float32).reshape(1)
        else:
            a = np.ascontiguousarray(action, dtype=np.float32).reshape(-1)
        self._batch.step(a)
        reward = float(self._batch.rewards()[0])
        terminated = bool(self._batch.terminated()[0])
        truncated = bool(self._batch.truncated()[0])
        info: dict[str, Any] = {}
        if terminated or truncated:
            self._done = True
            meta = self._batch.final_meta()[0]
            info["episode"] = {"r": float(meta[2:3].view(np.float32)[0]), "l": int(meta[1])}
            if self.metric_name:
                info["episode"][self.metric_name] = float(self._batch.final_metric()[0])
            if self._hybrid:
                obs = {"pixels": self._batch.final_pixels([0])[0], "state": self._batch.final_obs()[0].copy()}
            elif self._pixels:
                obs = self._batch.final_pixels([0])[0]
            else:
                obs = self._batch.final_obs()[0].copy()
        else:
            obs = self._obs()
        return obs, reward, terminated, truncated, info

    def render(self):
        if self.render_mode is None:
            return None
        return np.repeat(self._batch.frames()[0][..., None], 3, axis=-1)
