"""``obs="pixels+state"``: the frame stack and the env's scalars as a ``gymnasium.spaces.Dict``
(``"pixels"``, ``"state"``), in the vector env, the single env, SB3's adapter and a loaded
policy; an env without scalars refuses the mode."""

from __future__ import annotations

import pathlib
import subprocess

import gymnasium as gym
import numpy as np
import pytest

import gpugym

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_hybrid_spaces_hold_the_frames_of_a_pixel_batch_and_the_scalars():
    kw = dict(num_envs=6, backend="cpu", seed=2, heat_per_shot=0.3)
    hy = gpugym.make_vec("assault", obs="pixels+state", **kw)
    px = gpugym.make_vec("assault", obs="pixels", **kw)
    assert hy.batch.scalar_names == ["lives", "heat"] and px.batch.scalar_names == []
    space = hy.single_observation_space
    assert isinstance(space, gym.spaces.Dict) and set(space.spaces) == {"pixels", "state"}
    assert space["pixels"] == gym.spaces.Box(0, 255, (4, 64, 64), np.uint8)
    assert space["state"] == gym.spaces.Box(0.0, 1.0, (2,), np.float32)
    o, _ = hy.reset()
    p, _ = px.reset()
    assert o["pixels"].shape == (6, 4, 64, 64) and o["pixels"].dtype == np.uint8
    assert o["state"].shape == (6, 2) and o["state"].dtype == np.float32
    np.testing.assert_array_equal(o["pixels"], p)
    np.testing.assert_array_equal(o["state"], np.tile([1.0, 0.0], (6, 1)))  # four lives of four, cold
    assert hy.observation_space.contains(o)
    rng = np.random.default_rng(0)
    hot, ended = False, False
    for _ in range(2000):
        a = rng.integers(0, 4, size=6)
        o, r, term, trunc, info = hy.step(a)
        p, *_ = px.step(a)
        np.testing.assert_array_equal(o["pixels"], p)
        hot |= bool((o["state"][:, 1] > 0.2).any())
        if info:
            for i in np.flatnonzero(info["_final_obs"]):
                final = info["final_obs"][i]
                assert set(final) == {"pixels", "state"} and final["pixels"].shape == (4, 64, 64)
                assert final["state"][0] == 0.0, "a game ends with no lives left"
                assert o["state"][i, 0] == 1.0, "the next game starts with four"
                ended = True
    assert hot and ended


def test_hybrid_single_env_passes_check_env_and_next_step_mode_shows_final_dicts():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("gpugym/Assault-v0", obs="pixels+state").unwrapped
    check_env(env)
    o, _ = env.reset(seed=1)
    assert env.observation_space.contains(o)
    nxt = gpugym.make_vec("assault", obs="pixels+state", num_envs=3, backend="cpu", seed=1,
                          max_episode_steps=5, autoreset_mode="next_step")
    nxt.reset()
    for _ in range(5):
        o, r, term, trunc, _ = nxt.step(np.zeros(3, dtype=np.int64))
    assert trunc.all() and o["state"].shape == (3, 2)
    o, r, term, trunc, _ = nxt.step(np.zeros(3, dtype=np.int64))
    assert np.all(r == 0) and not (term | trunc).any()
    np.testing.assert_array_equal(o["state"], np.tile([1.0, 0.0], (3, 1)))


def test_an_env_without_scalars_refuses_pixels_plus_state():
    with pytest.raises(ValueError, match="cartpole exposes no scalars.*assault"):
        gpugym.make_vec("cartpole", obs="pixels+state", num_envs=2, backend="cpu")


def test_sb3_multi_input_policy_trains_on_the_hybrid_batch():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from gpugym.sb3 import Sb3VecEnv

    venv = Sb3VecEnv("assault", num_envs=2, backend="cpu", obs="pixels+state", seed=0)
    model = PPO("MultiInputPolicy", venv, n_steps=16, batch_size=16, n_epochs=1, seed=0)
    model.learn(64)
    obs = venv.reset()
    assert set(obs) == {"pixels", "state"} and obs["state"].shape == (2, 2)
    actions, _ = model.predict(obs, deterministic=True)
    assert actions.shape == (2,)


def test_a_hybrid_ppo_run_loads_and_plays_as_gpugym_eval(gpugym_bin, tmp_path):
    import json

    out = tmp_path / "run"
    cfg = tmp_path / "hybrid.toml"
    cfg.write_text(
        '[env]\nenv = "assault"\nobs = "pixels+state"\n[env.params]\nmax_episode_steps = 300\n'
        '[ppo]\ntotal_timesteps = 512\nnum_envs = 4\nnum_steps = 64\ncnn = "fine"\n'
        "[run]\nseed = 3\neval_episodes = 2\n"
    )
    subprocess.run([str(gpugym_bin), "train", "--config", str(cfg), "--out", str(out), "--quiet",
                    "--backend", "cpu", "--learner", "cpu"], check=True, capture_output=True, text=True)
    report = json.loads(subprocess.run([str(gpugym_bin), "eval", "--run", str(out), "--episodes", "3", "--json"],
                                       check=True, capture_output=True, text=True).stdout)
    policy = gpugym.load_policy(out)
    assert policy.hybrid and policy.scalars == 2
    envs = policy.make_vec(3, seed=policy.eval_seed, backend="cpu")
    obs, _ = envs.reset()
    single = policy({"pixels": obs["pixels"][0], "state": obs["state"][0]})
    assert single == policy(obs)[0]
    returns, done = np.zeros(3), np.zeros(3, dtype=bool)
    while not done.all():
        obs, r, term, trunc, _ = envs.step(policy(obs))
        returns += np.where(done, 0.0, r)
        done |= term | trunc
    assert returns.mean() == pytest.approx(report["mean_return"], rel=1e-4, abs=1e-3)
    with pytest.raises(ValueError, match="pixels.*state"):
        policy(obs["pixels"])
