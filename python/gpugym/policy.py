"""A policy trained by ``gpugym train``, loaded from its run directory, as a plain callable.

    import gymnasium as gym, gpugym
    policy = gpugym.load_policy("runs/lunar_lander-1766600000")
    env = gym.make("LunarLander-v3")          # Gymnasium's own env, or any gpugym one
    obs, _ = env.reset(seed=0)
    obs, reward, terminated, truncated, _ = env.step(policy(obs))

The checkpoint is restored by the learner that wrote it (PPO, A2C, REINFORCE, SAC, DQN, TD3,
DDPG, ES, NEAT), on the CPU, so the policy acts as ``gpugym eval`` makes it act.
"""

from __future__ import annotations

import os

import numpy as np
from gymnasium import spaces

from gpugym import _gpugym

FRAME_SIDE = _gpugym.FRAME_SIDE
STACK = _gpugym.STACK


class TrainedPolicy:
    """Observations in (one, or a batch with a leading axis), env actions out: an ``int`` or an
    ``int64`` array for a discrete space, ``float32`` actions in the space's bounds for a
    continuous one. Deterministic (the distribution's mode) unless loaded with ``sample=True``.
    """

    def __init__(self, inner: _gpugym.Policy):
        self._inner = inner
        #: The env it was trained on (``lunar_lander``), its algorithm table (``ppo``) and
        #: the run's resolved config (TOML).
        self.env: str = inner.env
        self.algorithm: str = inner.algorithm
        self.config: str = inner.config
        #: ``pixels+state`` policies take a dict of ``"pixels"`` stacks and ``"state"``
        #: scalars (``observation_shape`` is the stack's; ``scalars`` counts the rest).
        self.hybrid = inner.obs == "pixels+state"
        self.scalars = inner.obs_len - STACK * FRAME_SIDE * FRAME_SIDE if self.hybrid else 0
        if inner.obs in ("pixels", "pixels+state"):
            self.observation_shape: tuple[int, ...] = (STACK, FRAME_SIDE, FRAME_SIDE)
        else:
            self.observation_shape = (inner.obs_len,)
        if inner.discrete:
            self.action_space: spaces.Space = spaces.Discrete(inner.discrete)
        else:
            low, high = inner.bounds
            self.action_space = spaces.Box(np.asarray(low, np.float32), np.asarray(high, np.float32))

    def __call__(self, obs):
        if self.hybrid:
            return self._call_hybrid(obs)
        a = np.asarray(obs)
        single = a.shape == self.observation_shape
        if single:
            a = a[None]
        if a.ndim != len(self.observation_shape) + 1 or a.shape[1:] != self.observation_shape:
            raise ValueError(
                f"obs: shape {np.shape(obs)}; this {self.env} policy takes {self.observation_shape} "
                f"or a batch (n, {', '.join(map(str, self.observation_shape))})"
            )
        flat = np.ascontiguousarray(a.reshape(a.shape[0], -1), dtype=np.float32)
        out = self._inner.act(flat)
        if isinstance(self.action_space, spaces.Discrete):
            idx = out[:, 0].astype(np.int64)
            return int(idx[0]) if single else idx
        return out[0] if single else out

    def _call_hybrid(self, obs):
        if not isinstance(obs, dict) or set(obs) != {"pixels", "state"}:
            raise ValueError(
                f"obs: {type(obs).__name__}; this {self.env} policy takes a dict with 'pixels' and 'state' (pixels+state)"
            )
        px, st = np.asarray(obs["pixels"]), np.asarray(obs["state"], dtype=np.float32)
        single = px.shape == self.observation_shape
        if single:
            px, st = px[None], st[None]
        n = px.shape[0] if px.ndim == 4 else -1
        if px.shape[1:] != self.observation_shape or st.shape != (n, self.scalars):
            raise ValueError(
                f"obs: pixels {np.shape(obs['pixels'])}, state {np.shape(obs['state'])}; this {self.env} policy takes "
                f"{self.observation_shape} and ({self.scalars},), or batches of both with the same leading axis"
            )
        flat = np.concatenate([px.reshape(n, -1).astype(np.float32), st], axis=1)
        out = self._inner.act(np.ascontiguousarray(flat))
        if isinstance(self.action_space, spaces.Discrete):
            idx = out[:, 0].astype(np.int64)
            return int(idx[0]) if single else idx
        return out[0] if single else out

    def make_vec(self, num_envs: int = 1, **kwargs):
        """A batch of the env the policy was trained on, as ``gpugym eval`` plays it (the run's
        ``run.eval_set`` applied); ``kwargs`` (``seed``, ``backend``, env params) override."""
        from gpugym.vector import GpugymVectorEnv

        return GpugymVectorEnv(self.env, num_envs=num_envs, **{**self._inner.env_kwargs(), **kwargs})

    @property
    def eval_seed(self) -> int:
        """The seed ``gpugym eval`` makes its batch with: ``make_vec(n, seed=policy.eval_seed)``
        plays the same episodes."""
        return self._inner.eval_seed

    def __repr__(self) -> str:
        return f"TrainedPolicy({self.algorithm} on {self.env}, obs {self.observation_shape}, {self.action_space})"


def load_policy(run_dir: str | os.PathLike, sample: bool = False, seed: int | None = None) -> TrainedPolicy:
    """The policy of a run directory (``config.toml`` and ``checkpoint.bin``, as ``gpugym train``
    writes them). ``sample=True`` draws actions from the policy as in training, seeded by
    ``seed`` (default: the seed ``gpugym eval --sample`` draws with). A missing or damaged checkpoint raises ``ValueError``
    naming the file."""
    return TrainedPolicy(_gpugym.load_policy(os.fspath(run_dir), sample, seed))
