"""`gpugym.load_policy`: a run of `gpugym train` as a callable, for every algorithm.

Each algorithm trains a few seconds with the CLI; its loaded policy must then play the
episodes `gpugym eval` plays (same batch seed) to the same returns, deterministic and
sampled. A PPO lander also plays Gymnasium's own LunarLander-v3 on the same terrains, with
the engines' dispersion off there and here, to the same returns.
"""

from __future__ import annotations

import json
import pathlib
import subprocess

import numpy as np
import pytest

import gpugym

ROOT = pathlib.Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs"

# Config, overrides: a few seconds of training each (a policy, not a good one).
RUNS = {
    "ppo_lunar_lander": ("ppo_lunar_lander.toml", ["ppo.total_timesteps=65536"]),
    "a2c_cartpole": ("a2c_cartpole.toml", ["a2c.total_timesteps=4096"]),
    "dqn_lunar_lander": ("dqn_lunar_lander.toml", ["dqn.total_timesteps=3000", "dqn.learning_starts=1000"]),
    "sac_moon": ("sac_moon.toml", ["sac.total_timesteps=2000", "sac.learning_starts=1000"]),
    "td3_moon": ("td3_moon.toml", ["td3.total_timesteps=2000", "td3.learning_starts=1000"]),
    "ddpg_moon": ("ddpg_moon.toml", ["ddpg.total_timesteps=2000", "ddpg.learning_starts=1000"]),
    "es_cartpole": ("es_cartpole.toml", ["es.generations=2", "es.population=16"]),
    "neat_cartpole": ("neat_cartpole.toml", ["neat.generations=2", "neat.pop_size=20"]),
    "ppo_pixel_lander": ("ppo_pixel_lander.toml", ["ppo.total_timesteps=1024"]),
}
EPISODES = {"ppo_pixel_lander": 2}


@pytest.fixture(scope="module")
def runs(gpugym_bin, tmp_path_factory):
    made = {}

    def run(name):
        if name not in made:
            config, sets = RUNS[name]
            out = tmp_path_factory.mktemp(name) / "run"
            args = [str(gpugym_bin), "train", "--config", str(CONFIGS / config), "--out", str(out), "--quiet",
                    "--backend", "cpu", "--learner", "cpu", "--set", "run.eval_episodes=2"]
            for s in sets:
                args += ["--set", s]
            subprocess.run(args, check=True, capture_output=True, text=True)
            made[name] = out
        return made[name]

    return run


def _eval_cli(gpugym_bin, run, episodes, sample):
    args = [str(gpugym_bin), "eval", "--run", str(run), "--episodes", str(episodes), "--json"]
    if sample:
        args.append("--sample")
    done = subprocess.run(args, check=True, capture_output=True, text=True)
    return json.loads(done.stdout)


def _play(policy, episodes):
    """The first episode of each of `episodes` instances, made as `gpugym eval` makes them:
    (returns, lengths in physics steps, as `gpugym eval` counts them)."""
    envs = policy.make_vec(episodes, seed=policy.eval_seed, backend="cpu")
    repeat = envs.unwrapped._batch.action_repeat
    obs, _ = envs.reset()
    returns = np.zeros(episodes)
    lengths = np.zeros(episodes, dtype=np.int64)
    done = np.zeros(episodes, dtype=bool)
    while not done.all():
        obs, reward, term, trunc, _ = envs.step(policy(obs))
        returns += np.where(done, 0.0, reward)
        lengths += ~done
        done |= term | trunc
    envs.close()
    return returns, lengths * repeat


@pytest.mark.parametrize("name", list(RUNS))
@pytest.mark.parametrize("sample", [False, True], ids=["mode", "sampled"])
def test_a_loaded_policy_plays_as_gpugym_eval_plays(name, sample, runs, gpugym_bin):
    run = runs(name)
    episodes = EPISODES.get(name, 16)
    report = _eval_cli(gpugym_bin, run, episodes, sample)
    policy = gpugym.load_policy(run, sample=sample)
    assert policy.algorithm == RUNS[name][0].split("_")[0]
    returns, lengths = _play(policy, episodes)
    assert report["episodes"] == episodes
    assert lengths.mean() == pytest.approx(report["mean_length"], abs=1e-9)
    assert returns.mean() == pytest.approx(report["mean_return"], rel=1e-4, abs=1e-3)


def test_single_and_batched_observations_give_the_same_actions(runs):
    policy = gpugym.load_policy(runs("ppo_lunar_lander"))
    assert isinstance(policy.action_space, gpugym.policy.spaces.Discrete) and policy.action_space.n == 4
    obs = np.random.default_rng(0).normal(size=(32, 8)).astype(np.float32)
    batch = policy(obs)
    assert batch.shape == (32,) and batch.dtype == np.int64
    assert [policy(o) for o in obs] == batch.tolist()
    assert len(set(batch.tolist())) > 1, "32 random observations all got one action"


def test_sampled_actions_repeat_with_the_seed_and_differ_from_the_mode(runs):
    run = runs("sac_moon")
    obs = np.random.default_rng(1).normal(size=(64, 8)).astype(np.float32)
    mode = gpugym.load_policy(run)(obs)
    a = gpugym.load_policy(run, sample=True, seed=3)(obs)
    b = gpugym.load_policy(run, sample=True, seed=3)(obs)
    c = gpugym.load_policy(run, sample=True, seed=4)(obs)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert not np.allclose(a, mode)
    space = gpugym.load_policy(run).action_space
    assert a.shape == (64, 3) and (a >= space.low).all() and (a <= space.high).all()


def test_bad_runs_and_observations_are_errors_naming_them(runs, tmp_path):
    with pytest.raises(ValueError, match="no such run directory"):
        gpugym.load_policy(tmp_path / "nothing")
    run = runs("ppo_lunar_lander")
    damaged = tmp_path / "damaged"
    damaged.mkdir()
    (damaged / "config.toml").write_text((run / "config.toml").read_text())
    data = bytearray((run / "checkpoint.bin").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (damaged / "checkpoint.bin").write_bytes(bytes(data))
    with pytest.raises(ValueError, match="checkpoint.bin.*checksum"):
        gpugym.load_policy(damaged)
    policy = gpugym.load_policy(run)
    with pytest.raises(ValueError, match=r"obs: shape \(7,\)"):
        policy(np.zeros(7, np.float32))
    with pytest.raises(ValueError, match="`obs`: NaN in observation 1"):
        policy(np.array([[0.0] * 8, [np.nan] * 8], np.float32))


@pytest.fixture(scope="module")
def box2d():
    pytest.importorskip("Box2D")
    from gymnasium.envs.box2d import lunar_lander

    return lunar_lander


def test_a_lander_trained_here_plays_gymnasiums_own_env_the_same(runs, box2d):
    """20 episodes: Gymnasium's terrain and first push given to ours, the engines'
    dispersion off in both: the same actions, lengths and returns (within 2e-5 a step)."""
    import gymnasium as gym
    from gymnasium.utils import seeding

    class NoDispersion:
        def uniform(self, low=0.0, high=1.0, size=None):
            return 0.0

    policy = gpugym.load_policy(runs("ppo_lunar_lander"))
    theirs_all, ours_all = [], []
    for seed in range(20):
        rng, _ = seeding.np_random(seed)
        heights = rng.uniform(0, box2d.VIEWPORT_H / box2d.SCALE / 2, size=(12,))
        force = [rng.uniform(-1000.0, 1000.0), rng.uniform(-1000.0, 1000.0)]
        theirs = gym.make("LunarLander-v3")
        obs_t, _ = theirs.reset(seed=seed)
        theirs.unwrapped._np_random = NoDispersion()
        ours = gpugym.make("lunar_lander", backend="cpu", dispersion=0.0)
        obs_o, _ = ours.reset(seed=seed, options={"heights": heights, "initial_force": force})
        totals = []
        for env, obs in ((theirs, obs_t), (ours, obs_o)):
            total, steps = 0.0, 0
            while True:
                obs, r, term, trunc, _ = env.step(policy(obs))
                total += r
                steps += 1
                if term or trunc:
                    break
            totals.append((total, steps))
        theirs.close()
        assert totals[0][1] == totals[1][1], f"episode {seed}: {totals}"
        # Per step the rewards differ by at most 1.5e-5 (our shaping term is kept in f32).
        assert totals[0][0] == pytest.approx(totals[1][0], abs=2e-5 * steps), f"episode {seed}: {totals}"
        theirs_all.append(totals[0][0])
        ours_all.append(totals[1][0])
    print(f"20 episodes: Gymnasium {np.mean(theirs_all):.2f}, gpugym {np.mean(ours_all):.2f}")
