"""Play trained gpugym runs on Gymnasium's own env: the number a user of Gymnasium sees.

    target/test-python/bin/python benches/on_gymnasium.py RUN_DIR... [--episodes 100] [--sample]

Each run's policy (`gpugym.load_policy`) plays Gymnasium's `LunarLander-v3` (or
`LunarLanderContinuous-v3`, by the run's `action_mode`) with Gymnasium's own dispersion, wind
off, or `BipedalWalker-v3` (`BipedalWalkerHardcore-v3` for a `hardcore` run), seeds 0 to
episodes-1: one JSON line per run with the mean and standard deviation of the return and the
share of episodes at or above Gymnasium's "solved" (200 for the lander, 300 for the walker). Needs `pip install ./python gymnasium
"box2d==2.3.10"` (scripts/test.sh puts all of it in target/test-python).
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np

import gpugym

IDS = {
    "lunar_lander": {"discrete": "LunarLander-v3", "continuous": "LunarLanderContinuous-v3"},
    "bipedal_walker": {"normal": "BipedalWalker-v3", "hardcore": "BipedalWalkerHardcore-v3"},
}
SOLVED = {"lunar_lander": 200.0, "bipedal_walker": 300.0}


def play(run: str, episodes: int, sample: bool) -> dict:
    policy = gpugym.load_policy(run, sample=sample)
    if policy.env not in IDS:
        raise SystemExit(f"{run}: a `{policy.env}` run; Gymnasium has a peer for {sorted(IDS)} only")
    if policy.env == "bipedal_walker":
        mode = "hardcore" if str(policy._inner.env_kwargs().get("hardcore", False)).lower() == "true" else "normal"
    else:
        mode = "continuous" if not isinstance(policy.action_space, gym.spaces.Discrete) else "discrete"
    env = gym.make(IDS[policy.env][mode])
    returns = []
    for seed in range(episodes):
        obs, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(policy(obs))
            total += r
            done = term or trunc
        returns.append(total)
    env.close()
    r = np.asarray(returns)
    return {
        "run": run,
        "gymnasium_id": IDS[policy.env][mode],
        "policy": "sampled" if sample else "deterministic",
        "episodes": episodes,
        "mean_return": round(float(r.mean()), 2),
        "std_return": round(float(r.std()), 2),
        "solved_share": round(float((r >= SOLVED[policy.env]).mean()), 3),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--sample", action="store_true")
    a = ap.parse_args()
    if a.episodes < 1:
        raise SystemExit(f"--episodes {a.episodes}: expected >= 1")
    for run in a.runs:
        print(json.dumps(play(run, a.episodes, a.sample)), flush=True)


if __name__ == "__main__":
    main()
