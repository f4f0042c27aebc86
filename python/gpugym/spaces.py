"""Gymnasium spaces of a gpugym batch."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from gpugym._gpugym import Batch


def single_spaces(batch: Batch) -> tuple[spaces.Space, spaces.Space]:
    """(observation space, action space) of one instance. ``pixels+state`` is a ``Dict`` of
    the frame stack (``"pixels"``) and the env's scalars (``"state"``, named by
    ``batch.scalar_names``), the layout Stable-Baselines3's ``MultiInputPolicy`` takes."""
    if batch.obs_mode == "pixels":
        obs = spaces.Box(0, 255, shape=(4, 64, 64), dtype=np.uint8)
    elif batch.obs_mode == "pixels+state":
        low, high = batch.scalar_bounds
        obs = spaces.Dict(
            {
                "pixels": spaces.Box(0, 255, shape=(4, 64, 64), dtype=np.uint8),
                "state": spaces.Box(np.asarray(low, np.float32), np.asarray(high, np.float32), dtype=np.float32),
            }
        )
    else:
        low, high = batch.obs_bounds
        obs = spaces.Box(np.asarray(low, np.float32), np.asarray(high, np.float32), dtype=np.float32)
    kind = batch.action_space
    if kind[0] == "discrete":
        act = spaces.Discrete(kind[1])
    else:
        act = spaces.Box(np.asarray(kind[1], np.float32), np.asarray(kind[2], np.float32), dtype=np.float32)
    return obs, act
