"""The Gymnasium vector API as gpugym implements it: spaces, dtypes, autoreset and final_obs,
termination vs truncation, episode statistics with their masks, seeding, memory sharing."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import gpugym
from conftest import VARIANTS


@pytest.mark.parametrize("env,params", VARIANTS)
@pytest.mark.parametrize("obs", ["state", "pixels"])
def test_spaces_shapes_and_dtypes(env, params, obs):
    e = gpugym.make_vec(env, num_envs=6, backend="cpu", obs=obs, seed=3, **params)
    assert e.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert e.num_envs == 6
    o, info = e.reset()
    assert info == {}
    if obs == "pixels":
        assert e.single_observation_space == gym.spaces.Box(0, 255, (4, 64, 64), np.uint8)
    else:
        assert e.single_observation_space.dtype == np.float32
        assert len(e.single_observation_space.shape) == 1
    assert o.shape == (6, *e.single_observation_space.shape)
    assert o.dtype == e.single_observation_space.dtype
    assert e.observation_space.contains(o)
    if isinstance(e.single_action_space, gym.spaces.Discrete):
        assert isinstance(e.action_space, gym.spaces.MultiDiscrete)
        assert e.action_space.shape == (6,)
    else:
        assert e.action_space.shape == (6, *e.single_action_space.shape)
    e.action_space.seed(0)
    for _ in range(20):
        o, r, term, trunc, info = e.step(e.action_space.sample())
        assert e.observation_space.contains(o)
        assert r.shape == (6,) and r.dtype == np.float32 and np.isfinite(r).all()
        assert term.dtype == np.bool_ and trunc.dtype == np.bool_
        assert term.shape == trunc.shape == (6,)


def run_until_done(e, seed=0, limit=500):
    """Step with random actions until some instance finishes; return everything seen."""
    e.action_space.seed(seed)
    prev, _ = e.reset()
    prev = prev.copy()
    returns = np.zeros(e.num_envs)
    lengths = np.zeros(e.num_envs, dtype=int)
    for _ in range(limit):
        o, r, term, trunc, info = e.step(e.action_space.sample())
        returns += r
        lengths += 1
        done = term | trunc
        if done.any():
            return prev, o.copy(), r.copy(), term.copy(), trunc.copy(), info, returns, lengths
        prev = o.copy()
    raise AssertionError("no episode finished")


def test_same_step_autoreset_final_obs_and_episode_stats():
    e = gpugym.make_vec("cartpole", num_envs=32, backend="cpu", seed=7)
    prev, o, r, term, trunc, info, returns, lengths = run_until_done(e)
    done = term | trunc
    for key in ("_final_obs", "_final_info", "_episode"):
        assert info[key].dtype == np.bool_
        np.testing.assert_array_equal(info[key], done)
    for i in range(e.num_envs):
        if done[i]:
            final = info["final_obs"][i]
            assert final.shape == (4,) and final.dtype == np.float32
            # CartPole ends past the pole angle or the track edge...
            assert abs(final[2]) > 0.2094 or abs(final[0]) > 2.4
            # ...and the returned observation is already the next episode's first one.
            assert np.all(np.abs(o[i]) <= 0.05)
            assert info["episode"]["r"][i] == pytest.approx(returns[i])
            assert info["episode"]["l"][i] == lengths[i]
            assert info["final_info"]["episode"]["l"][i] == lengths[i]
        else:
            assert info["final_obs"][i] is None
            assert info["episode"]["r"][i] == 0 and info["episode"]["l"][i] == 0


def test_truncation_is_not_termination():
    # A 12-step limit: every episode that is still balancing at step 12 is truncated.
    e = gpugym.make_vec("cartpole", num_envs=16, backend="cpu", seed=1, max_episode_steps=12)
    e.reset()
    zeros = np.zeros(16, dtype=np.int64)
    for t in range(1, 13):
        # Alternating pushes keep the pole up for 12 steps.
        o, r, term, trunc, info = e.step(zeros + (t % 2))
        if t < 12:
            assert not trunc.any() and not term.any()
    assert trunc.all() and not term.any()
    np.testing.assert_array_equal(info["episode"]["l"], np.full(16, 12))
    np.testing.assert_array_equal(info["episode"]["r"], np.full(16, 12.0, np.float32))
    # Termination without truncation: push one way until the pole falls.
    e = gpugym.make_vec("cartpole", num_envs=4, backend="cpu", seed=2)
    e.reset()
    for _ in range(100):
        o, r, term, trunc, info = e.step(np.ones(4, dtype=np.int64))
        if term.any():
            break
    assert term.any() and not trunc.any()


def test_env_metric_in_episode_info():
    e = gpugym.make_vec("moon", num_envs=8, backend="cpu", seed=0, max_episode_steps=30)
    e.reset()
    for _ in range(30):
        _, _, _, trunc, info = e.step(e.action_space.sample())
    assert trunc.all()
    assert set(info["episode"]) == {"r", "l", "hits"}
    assert info["episode"]["hits"].dtype == np.float32


def rollout(e, steps, seed):
    rng = np.random.default_rng(seed)
    obs = [e.reset()[0].copy()]
    rewards, flags = [], []
    for _ in range(steps):
        if isinstance(e.single_action_space, gym.spaces.Discrete):
            a = rng.integers(0, e.single_action_space.n, size=e.num_envs)
        else:
            lo, hi = e.single_action_space.low, e.single_action_space.high
            a = rng.uniform(lo, hi, size=(e.num_envs, *lo.shape)).astype(np.float32)
        o, r, term, trunc, _ = e.step(a)
        obs.append(o.copy())
        rewards.append(r.copy())
        flags.append(np.stack([term, trunc]).copy())
    return np.stack(obs), np.stack(rewards), np.stack(flags)


def test_seeding_is_deterministic():
    def make(seed=0):
        return gpugym.make_vec("moon", num_envs=8, backend="cpu", seed=seed)

    a, b = rollout(make(5), 50, 0), rollout(make(5), 50, 0)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    c = rollout(make(6), 50, 0)
    assert not np.array_equal(a[0][0], c[0][0]), "another seed starts other episodes"
    # reset(seed=...) overrides the constructor's seed, and repeats itself.
    e = make(0)
    o1 = e.reset(seed=5)[0].copy()
    e.step(e.action_space.sample())
    o2 = e.reset(seed=5)[0].copy()
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(o1, a[0][0])
    # An unseeded reset after the first starts new episodes, the same ones in every process.
    o3 = e.reset()[0].copy()
    assert not np.array_equal(o2, o3)
    f = make(0)
    f.reset(seed=5)
    np.testing.assert_array_equal(f.reset()[0], o3)


def test_views_share_memory_and_copy_gives_fresh_arrays():
    e = gpugym.make_vec("cartpole", num_envs=4, backend="cpu")
    o1, _ = e.reset()
    o2, r2, *_ = e.step(np.zeros(4, dtype=np.int64))
    assert np.shares_memory(o1, o2), "copy=False hands out the batch's own buffer"
    assert not o2.flags.writeable and not r2.flags.writeable
    with pytest.raises(ValueError):
        o2[0, 0] = 1.0
    e.close()
    assert np.isfinite(o2).all(), "a view outlives close()"
    c = gpugym.make_vec("cartpole", num_envs=4, backend="cpu", copy=True)
    p1, _ = c.reset()
    p2, *_ = c.step(np.zeros(4, dtype=np.int64))
    assert not np.shares_memory(p1, p2)
    assert p2.flags.writeable


def test_pixel_final_obs_and_render():
    e = gpugym.make_vec("pixel_lander", num_envs=8, backend="cpu", seed=4, max_episode_steps=9, render_mode="rgb_array")
    prev, o, r, term, trunc, info, _, _ = run_until_done(e)
    done = term | trunc
    assert done.all(), "every instance hits the 9-step limit together"
    for i in range(8):
        final = info["final_obs"][i]
        assert final.shape == (4, 64, 64) and final.dtype == np.uint8
        # The final stack is the previous one moved on by one frame.
        np.testing.assert_array_equal(final[:3], prev[i, 1:])
        # The returned stack is the new episode's: its first frame, four times.
        for k in range(3):
            np.testing.assert_array_equal(o[i, k], o[i, 3])
    frames = e.render()
    assert frames.shape == (8, 64, 64, 3) and frames.dtype == np.uint8
    np.testing.assert_array_equal(frames[..., 0], o[:, 3])
    np.testing.assert_array_equal(e.frames(), o[:, 3])


def test_registered_ids_make_vec_and_make():
    for name, env_id in gpugym.ENV_IDS.items():
        assert env_id in gym.registry, env_id
    v = gym.make_vec("gpugym/PixelLander-v0", num_envs=3, backend="cpu")
    assert isinstance(v, gpugym.GpugymVectorEnv)
    assert v.observation_space.shape == (3, 4, 64, 64)
    s = gym.make("gpugym/CartPole-v1")
    o, _ = s.reset(seed=0)
    assert o.shape == (4,)
    assert s.step(0)[0].shape == (4,)


@pytest.mark.parametrize("env_id", sorted(gpugym.ENV_IDS.values()))
def test_single_env_passes_gymnasium_check_env(env_id):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, render_mode="rgb_array").unwrapped
    check_env(env, skip_render_check=False)


def test_single_env_episode_ends_with_its_final_observation():
    env = gpugym.make("cartpole", seed=3)
    env.reset(seed=3)
    total = 0.0
    for _ in range(500):
        o, r, term, trunc, info = env.step(1)
        total += r
        if term or trunc:
            break
    assert term and (abs(o[2]) > 0.2094 or abs(o[0]) > 2.4)
    assert info["episode"]["r"] == total
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)


def test_next_step_autoreset_holds_the_reset_observation_for_one_step():
    kw = dict(num_envs=16, backend="cpu", seed=3)
    nxt = gpugym.make_vec("cartpole", autoreset_mode="next_step", **kw)
    same = gpugym.make_vec("cartpole", **kw)
    assert nxt.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    rng = np.random.default_rng(0)
    nxt.reset()
    same.reset()
    a = rng.integers(0, 2, size=16)
    ended = None
    for _ in range(200):
        o, r, term, trunc, info = nxt.step(a)
        os_, rs, terms, truncs, infos = same.step(a)
        # Until the first end both modes are the same batch.
        np.testing.assert_array_equal(r, rs)
        done = term | trunc
        if done.any():
            ended = np.flatnonzero(done)
            # NEXT_STEP shows the final observation where SAME_STEP puts it in info.
            for i in ended:
                np.testing.assert_array_equal(o[i], infos["final_obs"][i])
            np.testing.assert_array_equal(info["_episode"], done)
            assert "final_obs" not in info
            reset_obs = os_[ended].copy()
            break
        a = rng.integers(0, 2, size=16)
    assert ended is not None
    # The next step: reward 0, not done, the reset observation; the action is ignored.
    o, r, term, trunc, info = nxt.step(np.ones(16, dtype=np.int64))
    np.testing.assert_array_equal(o[ended], reset_obs)
    assert np.all(r[ended] == 0) and not term[ended].any() and not trunc[ended].any()
    # ...and after it the held instances step again.
    o2, r2, *_ = nxt.step(np.ones(16, dtype=np.int64))
    assert np.all(r2[ended] == 1.0) and not np.array_equal(o2[ended], reset_obs)


def test_next_step_pixels_show_the_final_stack_then_the_reset_stack():
    e = gpugym.make_vec("pixel_lander", num_envs=4, backend="cpu", seed=1, max_episode_steps=5,
                        autoreset_mode="next_step")
    prev, _ = e.reset()
    for t in range(5):
        before = prev.copy()
        prev, r, term, trunc, info = e.step(e.action_space.sample())
    assert trunc.all()
    np.testing.assert_array_equal(prev[:, :3], before[:, 1:])  # the final stack moved on by one
    o, r, term, trunc, _ = e.step(e.action_space.sample())
    assert np.all(r == 0) and not (term | trunc).any()
    for k in range(3):
        np.testing.assert_array_equal(o[:, k], o[:, 3])  # a fresh stack: the first frame four times
