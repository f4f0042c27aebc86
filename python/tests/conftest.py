"""Shared fixtures: the repository root, the `gpugym` binary, the GPU adapter rule."""

from __future__ import annotations

import os
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]

#: Every env with the variants the tests step (env, params).
VARIANTS = [
    ("moon", {}),
    ("moon", {"action_mode": "discrete"}),
    ("pixel_lander", {}),
    ("lander", {}),
    ("quadcopter", {}),
    ("quadcopter", {"mode": "planar"}),
    ("dino", {}),
    ("cartpole", {}),
]


def require(var: str) -> bool:
    return os.environ.get(var) == "1"


@pytest.fixture(scope="session")
def gpugym_bin() -> pathlib.Path:
    """The CLI built by `cargo test --release` (or GPUGYM_BIN); skipped when absent unless
    GPUGYM_REQUIRE_BIN=1."""
    path = pathlib.Path(os.environ.get("GPUGYM_BIN", ROOT / "target" / "release" / "gpugym"))
    if not path.exists():
        if require("GPUGYM_REQUIRE_BIN"):
            pytest.fail(f"GPUGYM_REQUIRE_BIN=1 but {path} does not exist (cargo build --release)")
        pytest.skip(f"SKIPPED: no gpugym binary at {path}")
    return path


@pytest.fixture(scope="session")
def gpu_ok() -> bool:
    """Whether a GPU adapter (lavapipe in CI) exists; GPUGYM_REQUIRE_GPU=1 makes its absence
    a failure, as for the Rust tests."""
    import gpugym

    try:
        gpugym.make_vec("cartpole", num_envs=1, backend="gpu").close()
        return True
    except RuntimeError as e:
        if require("GPUGYM_REQUIRE_GPU"):
            pytest.fail(f"GPUGYM_REQUIRE_GPU=1 but {e}")
        pytest.skip(f"SKIPPED: no GPU adapter: {e}")
