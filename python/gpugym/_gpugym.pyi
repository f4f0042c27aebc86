"""Type stubs of the extension module (python/src/lib.rs): one batch of N instances of one
env, stepped in Rust. The array methods return views of the batch's own buffers unless
they say otherwise; see ``gpugym.vector`` for how long a view holds its values."""

from typing import Literal, Optional, Union

import numpy as np
import numpy.typing as npt

FRAME_SIDE: int
STACK: int

ParamValue = Union[bool, int, float, str, list]

class Batch:
    def __init__(
        self,
        env: str,
        num_envs: int,
        seed: int = 0,
        backend: Literal["auto", "cpu", "gpu"] = "auto",
        obs: Optional[Literal["state", "pixels"]] = None,
        preset: Optional[str] = None,
        action_repeat: Optional[int] = None,
        params: Optional[dict[str, ParamValue]] = None,
    ) -> None: ...
    def reset(self, seed: Optional[int] = None) -> None: ...
    def reset_options(self, options: str, seed: Optional[int] = None) -> None: ...
    def step(self, actions: npt.NDArray[np.float32]) -> None: ...
    def step_holding(self, actions: npt.NDArray[np.float32], hold: npt.NDArray[np.uint8]) -> None: ...
    def obs(self) -> npt.NDArray[np.float32]: ...
    def final_obs(self) -> npt.NDArray[np.float32]: ...
    def pixels(self) -> npt.NDArray[np.uint8]: ...
    def rewards(self) -> npt.NDArray[np.float32]: ...
    def terminated(self) -> npt.NDArray[np.uint8]: ...
    def truncated(self) -> npt.NDArray[np.uint8]: ...
    def finished(
        self,
    ) -> Optional[
        tuple[
            npt.NDArray[np.int64],
            npt.NDArray[np.uint8],
            npt.NDArray[np.float32],
            npt.NDArray[np.int64],
            npt.NDArray[np.float32],
        ]
    ]: ...
    def final_meta(self) -> npt.NDArray[np.uint32]: ...
    def final_metric(self) -> npt.NDArray[np.float32]: ...
    def final_pixels(self, indices: list[int]) -> npt.NDArray[np.uint8]: ...
    def frames(self) -> npt.NDArray[np.uint8]: ...
    def bench_rust(self, steps: int, warmup: int = 10, seed: int = 0, gather: bool = True) -> float: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def env_name(self) -> str: ...
    @property
    def obs_mode(self) -> Literal["state", "pixels"]: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def obs_bounds(self) -> tuple[list[float], list[float]]: ...
    @property
    def action_space(
        self,
    ) -> Union[tuple[Literal["discrete"], int], tuple[Literal["box"], list[float], list[float]]]: ...
    @property
    def max_episode_steps(self) -> int: ...
    @property
    def action_repeat(self) -> int: ...
    @property
    def metric_name(self) -> Optional[str]: ...
    @property
    def describe(self) -> str: ...
    @property
    def config(self) -> str: ...

class Policy:
    """A run's policy from its checkpoint (``load_policy``); ``gpugym.TrainedPolicy`` wraps it."""

    def act(self, obs: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """``[n, obs_len]`` observations to ``[n, action_dim]`` env actions."""
    @property
    def env(self) -> str: ...
    @property
    def obs(self) -> Literal["state", "pixels"]: ...
    @property
    def obs_len(self) -> int: ...
    @property
    def algorithm(self) -> str: ...
    @property
    def config(self) -> str: ...
    def env_kwargs(self) -> dict[str, ParamValue]:
        """``make_vec``'s keywords for the env ``gpugym eval`` plays the policy on."""
    @property
    def eval_seed(self) -> int:
        """The seed of ``gpugym eval``'s batch."""
    @property
    def discrete(self) -> int:
        """Actions of a discrete space, or 0 for a continuous one."""
    @property
    def bounds(self) -> tuple[list[float], list[float]]: ...

def load_policy(run: str, sample: bool = False, seed: Optional[int] = None) -> Policy:
    """The policy of a ``gpugym train`` run directory, from its checkpoint."""

def envs() -> list[tuple[str, str, str]]:
    """Every registered env: (name, default obs mode, one-line summary)."""

def registry() -> list[tuple[str, str, str, str, list[list[str]], bool]]:
    """Every registered env: (name, Gymnasium id, default obs mode, summary, test variants,
    whether it has a GPU port)."""

def gym_aliases() -> list[tuple[str, str, str, str]]:
    """More Gymnasium ids: (env name, id, param, value)."""
