"""Shared fixtures: the repository root, the `gpugym` binary, the GPU adapter rule."""

from __future__ import annotations

import os
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]



def _value(v: str):
    """A `key=value` override's value as the Python value a keyword takes."""
    if v in ("true", "false"):
        return v == "true"
    for cast in (int, float):
        try:
            return cast(v)
        except ValueError:
            pass
    return v


def _variants(gpu_only: bool = False) -> list[tuple[str, dict]]:
    from gpugym._gpugym import registry

    return [
        (name, {k: _value(v) for k, v in (s.split("=", 1) for s in sets)})
        for name, _gym_id, _obs, _summary, variants, gpu in registry()
        if gpu or not gpu_only
        for sets in variants
    ]


#: Every env with the variants the tests step (env, keywords), from the crate's registry.
VARIANTS = _variants()
#: Those of the envs with a GPU port.
GPU_VARIANTS = _variants(gpu_only=True)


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
