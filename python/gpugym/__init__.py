"""gpugym: thousands of small RL environments stepped at once, as Gymnasium vector envs.

    import gpugym
    envs = gpugym.make_vec("pixel_lander", num_envs=4096, backend="auto", seed=0)
    obs, info = envs.reset()
    obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())

Importing gpugym registers every env with Gymnasium (``gym.make_vec("gpugym/CartPole-v1",
num_envs=...)``, ``gym.make("gpugym/CartPole-v1")``). See ``gpugym.vector`` for what the
returned arrays share with the batch and how long they hold their values.
"""

from __future__ import annotations

import os
import tempfile

# On a machine without a display the Vulkan loader prints "error: XDG_RUNTIME_DIR is invalid
# or not set" while wgpu probes the adapters. Harmless, but it reads as a failure: where the
# variable is unset, point it at a private directory (the loader only checks it).
if not os.environ.get("XDG_RUNTIME_DIR"):
    os.environ["XDG_RUNTIME_DIR"] = os.path.join(tempfile.gettempdir(), f"gpugym-xdg-{os.getuid() if hasattr(os, 'getuid') else 0}")

import gymnasium  # noqa: E402

from gpugym._gpugym import Batch, envs as _registry  # noqa: E402
from gpugym.env import GpugymEnv  # noqa: E402
from gpugym.vector import GpugymVectorEnv  # noqa: E402

__all__ = ["Batch", "GpugymEnv", "GpugymVectorEnv", "ENV_IDS", "envs", "make", "make_vec"]

#: gpugym env name -> Gymnasium id (under the ``gpugym/`` namespace).
ENV_IDS = {
    "moon": "gpugym/Moon-v0",
    "pixel_lander": "gpugym/PixelLander-v0",
    "lander": "gpugym/Lander-v0",
    "quadcopter": "gpugym/Quadcopter-v0",
    "dino": "gpugym/Dino-v0",
    "cartpole": "gpugym/CartPole-v1",
}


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
    names = {name for name, _, _ in _registry()}
    for name, env_id in ENV_IDS.items():
        if name not in names or env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="gpugym.env:GpugymEnv",
            vector_entry_point="gpugym.vector:GpugymVectorEnv",
            kwargs={"env": name},
        )


_register()
