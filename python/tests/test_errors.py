"""Bad input raises ValueError naming the key or value (the Rust error's text); the
interpreter never crashes."""

from __future__ import annotations

import numpy as np
import pytest

import gpugym


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"env": "cartpol"}, r"unknown env `cartpol`; expected one of: moon, .*cartpole"),
        ({"env": "cartpole", "num_envs": 0}, r"num_envs: 0; expected an integer >= 1"),
        ({"env": "cartpole", "backend": "tpu"}, r"backend: `tpu`"),
        ({"env": "cartpole", "obs": "rgb"}, r"`obs`"),
        ({"env": "cartpole", "preset": "nope"}, r"`preset`"),
        ({"env": "cartpole", "action_repeat": 0}, r"`action_repeat`: 0; expected 1 to 64"),
        ({"env": "cartpole", "gravity": -9.8}, r"`params.gravity`"),
        ({"env": "cartpole", "gravty": 9.8}, r"`params.gravty`; expected one of: .*gravity"),
        ({"env": "cartpole", "gravity": "heavy"}, r"params\] of env cartpole"),
        ({"env": "cartpole", "gravity": object()}, r"params.gravity: a value of type object"),
        ({"env": "cartpole", "seed": -1}, r"seed: -1"),
        ({"env": "cartpole", "render_mode": "human"}, r"render_mode"),
        ({"env": "moon", "num_envs": 1 << 40}, r"num_envs"),
    ],
)
def test_bad_config_values_name_the_key(kwargs, match):
    kwargs = dict(kwargs)
    env = kwargs.pop("env")
    n = kwargs.pop("num_envs", 4)
    with pytest.raises(ValueError, match=match):
        gpugym.make_vec(env, num_envs=n, **kwargs)


def test_bad_actions_name_the_instance_and_the_expected_space():
    e = gpugym.make_vec("cartpole", num_envs=4, backend="cpu")
    e.reset()
    with pytest.raises(ValueError, match=r"instance 2: 2 is not an integer in 0..2"):
        e.step(np.array([0, 1, 2, 0]))
    with pytest.raises(ValueError, match=r"\[4, 1\] = 4 floats for Discrete\(2\)"):
        e.step(np.zeros(5, dtype=np.int64))
    with pytest.raises(ValueError, match=r"instance 0"):
        e.step(np.array([np.nan, 0, 0, 0]))
    m = gpugym.make_vec("moon", num_envs=2, backend="cpu")
    m.reset()
    with pytest.raises(ValueError, match=r"instance 1.*component 2"):
        m.step(np.array([[0, 0, 0], [0, 0, 3.0]], dtype=np.float32))
    # After refused actions the batch steps on as before.
    o, *_ = e.step(np.zeros(4, dtype=np.int64))
    assert np.isfinite(o).all()


def test_bad_reset_arguments_and_use_after_close():
    e = gpugym.make_vec("cartpole", num_envs=2, backend="cpu")
    with pytest.raises(ValueError, match="seed"):
        e.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="seed: 4294967296"):
        e.reset(seed=2**32)
    with pytest.raises(ValueError, match="options"):
        e.reset(options={"reset_mask": np.ones(2, bool)})
    e.close()
    with pytest.raises(RuntimeError, match="closed"):
        e.step(np.zeros(2, dtype=np.int64))
