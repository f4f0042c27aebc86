"""The Stable-Baselines3 adapter (runs where stable-baselines3 is installed; CI stays lean)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from gpugym.sb3 import Sb3VecEnv  # noqa: E402


def test_sb3_adapter_keeps_sb3s_conventions():
    venv = Sb3VecEnv("cartpole", num_envs=8, backend="cpu", seed=0, max_episode_steps=20)
    venv.seed(3)
    obs = venv.reset()
    assert obs.shape == (8, 4)
    seen_term = False
    for _ in range(40):
        before = obs
        obs, rewards, dones, infos = venv.step(np.ones(8, dtype=np.int64))
        assert not np.shares_memory(before, obs), "SB3 keeps observations: they are copies"
        for i in np.flatnonzero(dones):
            info = infos[i]
            term_obs = info["terminal_observation"]
            assert term_obs.shape == (4,)
            assert info["episode"]["l"] <= 20
            if info["TimeLimit.truncated"]:
                assert info["episode"]["l"] == 20
            else:
                seen_term = True
                assert abs(term_obs[2]) > 0.2094 or abs(term_obs[0]) > 2.4
            assert np.all(np.abs(obs[i]) <= 0.05), "the returned observation starts the next episode"
    assert seen_term
    # Pushing right every step tips the pole; alternating pushes keep it up until the
    # 12-step limit truncates every episode.
    venv2 = Sb3VecEnv("cartpole", num_envs=4, backend="cpu", seed=1, max_episode_steps=12)
    venv2.reset()
    for t in range(1, 13):
        _, _, dones, infos = venv2.step(np.full(4, t % 2))
    assert dones.all() and all(i["TimeLimit.truncated"] for i in infos)
    assert all(i["episode"]["l"] == 12 for i in infos)
