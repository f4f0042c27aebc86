"""The Python batch is the Rust batch: the same transitions as Gymnasium's own CartPole-v1,
as the `gpugym step` oracle, and on the GPU backend as on the CPU reference."""

from __future__ import annotations

import json
import subprocess

import gymnasium as gym
import numpy as np
import pytest

import gpugym
from conftest import GPU_VARIANTS
from test_vector import rollout


def cartpole_transitions(steps=200, n=16, seed=11):
    """(obs before, action, obs after, reward, terminated, truncated, t, episode, index) for
    every instance-step of a random cartpole rollout; `after` is the final observation
    where the episode ended."""
    e = gpugym.make_vec("cartpole", num_envs=n, backend="cpu", seed=seed)
    rng = np.random.default_rng(seed)
    obs, _ = e.reset()
    obs = obs.copy()
    t = np.zeros(n, dtype=int)
    episode = np.zeros(n, dtype=int)
    out = []
    for _ in range(steps):
        a = rng.integers(0, 2, size=n)
        o, r, term, trunc, info = e.step(a)
        for i in range(n):
            after = info["final_obs"][i] if (term[i] or trunc[i]) else o[i]
            out.append((obs[i].copy(), int(a[i]), np.array(after), float(r[i]), bool(term[i]), bool(trunc[i]), int(t[i]), int(episode[i]), i))
        done = term | trunc
        t = np.where(done, 0, t + 1)
        episode += done
        obs = o.copy()
    return out


def test_cartpole_matches_gymnasiums_cartpole_step_for_step():
    env = gym.make("CartPole-v1").unwrapped
    env.reset(seed=0)
    checked = ends = 0
    for before, a, after, r, term, trunc, t, _, _ in cartpole_transitions():
        env.state = before.astype(np.float64)
        env.steps_beyond_terminated = None
        o, rg, tg, _, _ = env.step(a)
        np.testing.assert_allclose(after, o.astype(np.float32), rtol=1e-5, atol=1e-6)
        assert tg == term
        assert r == rg == 1.0
        checked += 1
        ends += term
    assert checked == 3200 and ends > 50


def test_transitions_match_the_gpugym_step_oracle(gpugym_bin):
    rows = cartpole_transitions(steps=60, n=8, seed=5)
    fields = ["x", "x_dot", "theta", "theta_dot"]
    lines = [
        json.dumps({
            "state": dict(zip(fields, map(float, before))),
            "action": a, "t": t, "seed": 5, "env_index": i, "episode": ep,
        })
        for before, a, _, _, _, _, t, ep, i in rows
    ]
    res = subprocess.run(
        [str(gpugym_bin), "step", "--env", "cartpole"],
        input="\n".join(lines) + "\n", capture_output=True, text=True, check=True,
    )
    answers = [json.loads(line) for line in res.stdout.splitlines()]
    assert len(answers) == len(rows)
    for (before, a, after, r, term, trunc, *_), ans in zip(rows, answers):
        np.testing.assert_array_equal(after, np.asarray(ans["obs"], np.float32))
        assert (r, term, trunc) == (ans["reward"], ans["terminated"], ans["truncated"])


@pytest.mark.parametrize("env,params", GPU_VARIANTS)
def test_gpu_backend_matches_the_cpu_reference(env, params, gpu_ok):
    obs_mode = "pixels" if env == "pixel_lander" else "state"
    runs = {
        b: rollout(gpugym.make_vec(env, num_envs=16, backend=b, obs=obs_mode, seed=9, **params), 40, 1)
        for b in ("cpu", "gpu")
    }
    assert_backends_agree(runs, obs_mode == "pixels", physics=env == "lunar_lander")


def assert_backends_agree(runs, pixels, physics=False):
    """Flags exact; rewards and observations within float tolerance. Frames are exact step
    for step; over a rollout float rounding may move an edge pixel. The rigid-body env's
    solver amplifies the backends' few-ulp differences (docs/PHYSICS.md, "On the GPU"), and
    its reward is a difference of shaping potentials of up to ~300: its tolerances are the
    Rust parity test's."""
    (o_c, r_c, f_c), (o_g, r_g, f_g) = runs["cpu"], runs["gpu"]
    np.testing.assert_array_equal(f_c, f_g)
    rtol, r_atol, o_atol = (2e-4, 1e-3, 2e-4) if physics else (1e-4, 1e-4, 1e-4)
    np.testing.assert_allclose(r_g, r_c, rtol=rtol, atol=r_atol)
    if pixels:
        assert np.mean(o_c != o_g) < 1e-3
    else:
        np.testing.assert_allclose(o_g, o_c, rtol=rtol, atol=o_atol)


@pytest.mark.parametrize("env", ["cartpole", "pixel_lander"])
def test_gpu_backend_holds_instances_as_the_cpu_does(env, gpu_ok):
    # NEXT_STEP mode: short episodes, so held steps come often.
    runs = {
        b: rollout(gpugym.make_vec(env, num_envs=8, backend=b, seed=2, max_episode_steps=7,
                                   autoreset_mode="next_step"), 30, 4)
        for b in ("cpu", "gpu")
    }
    assert (runs["cpu"][1] == 0).sum() >= 8 * 3, "held steps happened"
    assert_backends_agree(runs, env == "pixel_lander")
