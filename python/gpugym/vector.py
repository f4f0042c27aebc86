"""A gpugym batch as a ``gymnasium.vector.VectorEnv``.

What the batch does is what Gymnasium calls the SAME_STEP autoreset mode: an instance whose
episode ends in a step is reset in that same step, the returned observation is the new
episode's first one, and ``info["final_obs"]`` (with its ``_final_obs`` mask) holds the
observation the episode ended with. ``info["episode"]`` (mask ``_episode``) holds the
finished episodes' return ``r``, length ``l`` (physics steps) and the env's metric (moon
``hits``, lander ``landings``), as Gymnasium's ``RecordEpisodeStatistics`` writes them; the
same dict is in ``info["final_info"]``.

``autoreset_mode="next_step"`` gives Gymnasium's NEXT_STEP mode instead (what Ray RLlib's
env runners expect): the ending step returns the final observation, and the next step
returns the new episode's first observation with reward 0, not done, ignoring that
instance's action. It is exact: the batch holds those instances for that one step
(``Batch.step_holding``), so episodes start from their true reset state.

Memory: with ``copy=False`` (the default) the observation, reward, terminated and truncated
arrays that ``reset`` / ``step`` return are read-only views of the batch's own buffers: no
copy is made, and the next ``step`` or ``reset`` overwrites them in place. Keep a value
across steps with ``np.copy`` (or ask for ``copy=True``, which returns fresh arrays). Pixel
stacks are gathered from the frame rings into one buffer per step (the one copy). In
``info``, ``final_obs`` is one object array reused from step to step, and in state mode its
entries are read-only row views of the batch's final-observation buffer: both hold until
the next step, like the observations (``copy=True`` makes them fresh too). Pixel-mode final
stacks and every other ``info`` array are fresh. A view stays valid memory after
``close()``: the batch's buffers are freed when the last array that views them is gone.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from gpugym._gpugym import Batch
from gpugym.spaces import single_spaces

_UINT32 = 2**32


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def options_json(options: Any) -> str:
    """Reset options as the JSON object the batch reads (numpy arrays and scalars as lists
    and numbers)."""
    if not isinstance(options, dict):
        raise ValueError(f"options: {options!r}; expected a dict of reset draws")
    out = {}
    for key, value in options.items():
        if not isinstance(key, str):
            raise ValueError(f"options: key {key!r}; expected str keys")
        v = np.asarray(value)
        if v.dtype.kind not in "biuf":
            raise ValueError(f"options.{key}: {value!r}; expected numbers")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"options.{key}: {value!r}; expected finite numbers")
        out[key] = v.astype(np.int64 if v.dtype.kind in "biu" else np.float64).tolist()
    return json.dumps(out)


def check_seed(seed: Any) -> int | None:
    """A reset seed: None or an int in 0..2**32-1 (one seed keys every instance)."""
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise ValueError(
            f"seed: {seed!r}; expected an int in 0..4294967295 (instance i's episodes are keyed by (seed, i), "
            "so one seed serves the whole batch)"
        )
    if not 0 <= int(seed) < _UINT32:
        raise ValueError(f"seed: {seed}; expected an int in 0..4294967295")
    return int(seed)


class GpugymVectorEnv(VectorEnv):
    """``num_envs`` instances of one gpugym env, stepped together on the CPU or the GPU.

    ``GpugymVectorEnv("pixel_lander", num_envs=4096, backend="auto", obs="pixels", seed=0,
    preset=None, action_repeat=None, render_mode=None, copy=False, **params)``; ``params``
    are the env's params (as in a TOML config's ``[params]``). Bad values raise
    ``ValueError`` naming the key.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        env: str,
        num_envs: int = 1,
        *,
        backend: str = "auto",
        obs: str | None = None,
        seed: int = 0,
        preset: str | None = None,
        action_repeat: int | None = None,
        render_mode: str | None = None,
        copy: bool = False,
        autoreset_mode: str | AutoresetMode = AutoresetMode.SAME_STEP,
        **params: Any,
    ):
        try:
            mode = AutoresetMode(autoreset_mode) if isinstance(autoreset_mode, AutoresetMode) else {
                "same_step": AutoresetMode.SAME_STEP, "SameStep": AutoresetMode.SAME_STEP,
                "next_step": AutoresetMode.NEXT_STEP, "NextStep": AutoresetMode.NEXT_STEP,
            }[autoreset_mode]
        except (KeyError, TypeError, ValueError):
            mode = None
        if mode not in (AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP):
            raise ValueError(f"autoreset_mode: {autoreset_mode!r}; expected 'same_step' or 'next_step'")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: {render_mode!r}; expected None or 'rgb_array'")
        seed = check_seed(seed)
        self._batch = Batch(env, num_envs, seed, backend, obs, preset, action_repeat, params)
        b = self._batch
        self.num_envs = b.num_envs
        self.render_mode = render_mode
        self.copy = bool(copy)
        self.single_observation_space, self.single_action_space = single_spaces(b)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = dict(self.metadata)
        self.metadata["autoreset_mode"] = mode
        self._next_step = mode == AutoresetMode.NEXT_STEP
        self._pending = np.zeros(self.num_envs, dtype=np.uint8)  # NEXT_STEP: reset due now
        self.metric_name = b.metric_name
        self.max_episode_steps = b.max_episode_steps
        self._pixels = b.obs_mode != "state"
        # pixels+state: a dict of the stacks and the scalars (Gymnasium's Dict space).
        self._hybrid = b.obs_mode == "pixels+state"
        self._obs = _readonly(b.pixels() if self._pixels else b.obs())
        if self._hybrid:
            self._obs = {"pixels": self._obs, "state": _readonly(b.obs())}
        self._pixels_rw = b.pixels() if self._pixels else None  # NEXT_STEP writes final stacks here
        self._scalars = _readonly(b.obs()) if self._hybrid else None
        self._final_scalars = _readonly(b.final_obs()) if self._hybrid else None
        self._rewards = _readonly(b.rewards())
        self._terminated = _readonly(b.terminated().view(np.bool_))
        self._truncated = _readonly(b.truncated().view(np.bool_))
        self._final_obs = None if self._pixels else _readonly(b.final_obs())
        # info["final_obs"] (copy=False): one object array, reused from step to step (None
        # where the instance went on), and one row view of the batch's final-observation
        # buffer per instance (state mode), made once.
        self._final = np.full(self.num_envs, None, dtype=object)
        self._final_idx = np.zeros(0, dtype=np.intp)
        if not self._pixels:
            self._final_rows = np.empty(self.num_envs, dtype=object)
            self._final_rows[:] = list(self._final_obs)
        self._seed = seed
        self._np_random, _ = seeding.np_random(seed)
        self._np_random_seed = seed
        self._reset_once = False
        self._closed = False

    # --- what runs it ---------------------------------------------------------------------

    @property
    def batch(self) -> Batch:
        """The underlying ``gpugym._gpugym.Batch``."""
        self._check_open()
        return self._batch

    @property
    def backend(self) -> str:
        """What steps the batch: ``cpu (2 threads)`` or ``gpu: <adapter>``."""
        return self._batch.describe

    def __repr__(self) -> str:
        return f"GpugymVectorEnv({self._batch.env_name!r}, num_envs={self.num_envs}, {self._batch.describe})"

    # --- the vector API -------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start every instance's first episode.

        ``seed`` keys instance i's episodes by ``(seed, i)``; without one, the first reset
        uses the constructor's seed and later ones a seed drawn from ``np_random`` (so a
        second unseeded reset starts new episodes, reproducibly).
        """
        self._check_open()
        seed = check_seed(seed)
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seed)
        elif not self._reset_once:
            seed = self._seed
        else:
            seed = int(self.np_random.integers(0, _UINT32))
        self._reset_once = True
        self._pending[:] = 0
        if options:
            # The same reset draws for every instance (see ``GpugymEnv.reset``).
            self._batch.reset_options(options_json(options), seed)
        else:
            self._batch.reset(seed)
        return self._out(self._obs), {}

    def step(self, actions):
        """Step every instance; actions are ``[num_envs]`` ints (discrete) or
        ``[num_envs, action_dim]`` floats (box)."""
        self._check_open()
        a = np.ascontiguousarray(actions, dtype=np.float32).reshape(-1)
        if self._next_step:
            return self._step_next(a)
        self._batch.step(a)
        fin = self._batch.finished()
        info = {} if fin is None else self._episode_info(fin)
        return (
            self._out(self._obs),
            self._out(self._rewards),
            self._out(self._terminated),
            self._out(self._truncated),
            info,
        )

    def _step_next(self, a: np.ndarray):
        """NEXT_STEP: hold the instances that ended last step (their reset observation is
        what the batch shows), and show the final observation of those ending now."""
        if self._pending.any():
            self._batch.step_holding(a, self._pending)
        else:
            self._batch.step(a)
        fin = self._batch.finished()
        obs = self._obs
        info: dict[str, Any] = {}
        idx = np.zeros(0, dtype=np.int64)
        if fin is not None:
            idx = fin[0]
            info = self._episode_info(fin, final_obs=False)
            if self._pixels:
                # The gathered stacks are rebuilt from the rings at every step: the final
                # stacks can go straight into them.
                self._pixels_rw[idx] = self._batch.final_pixels(idx.tolist())
                if self._hybrid:
                    state = self._scalars.copy()
                    state[idx] = self._final_scalars[idx]
                    obs = {"pixels": obs["pixels"], "state": state}
            else:
                obs = obs.copy()
                obs[idx] = self._final_obs[idx]
        self._pending[:] = 0
        self._pending[idx] = 1
        return (
            obs if obs is not self._obs and not self._hybrid else self._out(obs),
            self._out(self._rewards),
            self._out(self._terminated),
            self._out(self._truncated),
            info,
        )

    def _episode_info(self, fin: tuple, final_obs: bool = True) -> dict[str, Any]:
        idx, done, ret, length, metric = fin
        done = done.view(np.bool_)
        episode = {"r": ret, "l": length}
        if self.metric_name:
            episode[self.metric_name] = metric
        if not final_obs:
            return {"episode": episode, "_episode": done}
        if self.copy:
            final = np.full(self.num_envs, None, dtype=object)
        else:
            final = self._final
            final[self._final_idx] = None
            self._final_idx = idx
        if self._hybrid:
            stacks = self._batch.final_pixels(idx.tolist())
            final[idx] = [{"pixels": p, "state": self._final_scalars[i].copy()} for p, i in zip(stacks, idx)]
        elif self._pixels:
            final[idx] = list(self._batch.final_pixels(idx.tolist()))
        elif self.copy:
            final[idx] = list(self._final_obs[idx])
        else:
            final[idx] = self._final_rows[idx]
        return {
            "final_obs": final,
            "_final_obs": done,
            "final_info": {"episode": episode, "_episode": done},
            "_final_info": done,
            "episode": episode,
            "_episode": done,
        }

    def _out(self, a):
        if isinstance(a, dict):
            return {k: v.copy() for k, v in a.items()} if self.copy else a
        return a.copy() if self.copy else a

    def render(self):
        """Every instance's current frame as RGB, ``[num_envs, 64, 64, 3]`` uint8 (the gray
        frame the agent sees, in three channels); None without ``render_mode="rgb_array"``."""
        self._check_open()
        if self.render_mode is None:
            return None
        return np.repeat(self._batch.frames()[..., None], 3, axis=-1)

    def frames(self) -> np.ndarray:
        """Every instance's current frame, ``[num_envs, 64, 64]`` uint8 gray."""
        self._check_open()
        return self._batch.frames()

    def close_extras(self, **kwargs: Any) -> None:
        # The batch's memory goes with the last reference to it (arrays may still view it).
        self._closed = True

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("this gpugym env is closed")
