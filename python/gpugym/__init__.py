"""gpugym: thousands of small RL environments stepped at once, as Gymnasium vector envs.

    import gpugym
    envs = gpugym.make_vec("pixel_lander", num_envs=4096, backend="auto", seed=0)
    obs, info = envs.reset()
    obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())

Importing gpugym registers every env with Gymnasium (``gym.make_vec("gpugym/CartPole-v1",
num_envs=...)``, ``gym.make("gpugym/CartPole-v1")``). See ``gpugym.vector`` for what the
returned arrays share with the batch and how long they hold their values.

``gpugym.load_policy(run_dir)`` turns a run of ``gpugym train`` into a callable from
observations to actions, for Gymnasium's own envs as well as gpugym's.
"""

from __future__ import annotations

import gymnasium

from gpugym._gpugym import Batch, envs as _registry, gym_aliases as _gym_aliases, registry as _full_registry
from gpugym.env import GpugymEnv
from gpugym.policy import TrainedPolicy, load_policy
from gpugym.vector import GpugymVectorEnv

__all__ = [
    "Batch",
    "GpugymEnv",
    "GpugymVectorEnv",
    "ENV_IDS",
    "GYM_ALIASES",
    "TrainedPolicy",
    "envs",
    "load_policy",
    "make",
    "make_vec",
]

#: gpugym env name -> Gymnasium id (under the ``gpugym/`` namespace), from the crate's registry.
ENV_IDS = {name: gym_id for name, gym_id, _obs, _summary, _variants, _gpu in _full_registry()}

#: More Gymnasium ids, each an env with one param set: id -> (env name, {param: value})
#: (``gpugym/LunarLanderContinuous-v3`` is ``lunar_lander`` with ``action_mode="continuous"``).
GYM_ALIASES = {gym_id: (name, {key: value}) for name, gym_id, key, value in _gym_aliases()}


def envs() -> list[tuple[str, str, str]]:
    """Every env: (name, default obs mode, summary), as ``gpugym envs`` lists them."""
    return list(_registry())


def make_vec(env: str, num_envs: int = 1, **kwargs) -> GpugymVectorEnv:
    """A batch of ``num_envs`` instances of ``env`` as a Gymnasium vector env.

    Keyword arguments: ``backend`` ("auto", "cpu", "gpu"), ``obs`` ("state", "pixels"),
    ``seed``, ``preset``, ``action_repeat``, ``render_mode`` ("rgb_array"), ``copy``; any
    other keyword is an env param (the ``[params]`` table of a TOML config).
    """
    return GpugymVectorEnv(env, num_envs=num_envs, **kwargs)


def make(env: str, **kwargs) -> GpugymEnv:
    """One instance of ``env`` as a plain ``gymnasium.Env`` (same keywords as make_vec)."""
    return GpugymEnv(env, **kwargs)


def _register() -> None:
    ids = [(env_id, {"env": name}) for name, env_id in ENV_IDS.items()]
    ids += [(env_id, {"env": name, **params}) for env_id, (name, params) in GYM_ALIASES.items()]
    for env_id, kwargs in ids:
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="gpugym.env:GpugymEnv",
            vector_entry_point="gpugym.vector:GpugymVectorEnv",
            kwargs=kwargs,
        )


_register()
