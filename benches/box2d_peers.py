"""LunarLander (or, with `bipedal` as the second argument, BipedalWalker) steps/s of the Box2D
peers on this machine, one JSON line each: Gymnasium's env (pybox2d, one env, one core) and
EnvPool's C++ one (`num_envs` envs on `threads` threads, async-free `step`, random actions
drawn beforehand). Used by `benches/lunar_lander_vs_box2d.sh` and
`benches/bipedal_walker_vs_box2d.sh`; needs `pip install gymnasium "box2d==2.3.10" pygame
envpool` (each peer is skipped when missing)."""

import json
import sys
import time

import numpy as np


def gymnasium_rate(steps: int, continuous: bool) -> float:
    import gymnasium as gym

    env = gym.make("LunarLander-v3", continuous=continuous).unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, 2)).astype(np.float32) if continuous else rng.integers(0, 4, steps)
    t = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t)


def envpool_rate(steps: int, num_envs: int, threads: int, continuous: bool) -> float:
    import envpool

    env = envpool.make_gymnasium(
        "LunarLanderContinuous-v3" if continuous else "LunarLander-v3", num_envs=num_envs, num_threads=threads, seed=0
    )
    env.reset()
    rng = np.random.default_rng(0)
    shape = (steps, num_envs, 2) if continuous else (steps, num_envs)
    actions = rng.uniform(-1, 1, shape).astype(np.float32) if continuous else rng.integers(0, 4, shape)
    t = time.perf_counter()
    for a in actions:
        env.step(a)
    return steps * num_envs / (time.perf_counter() - t)


def bipedal_rates(threads: int) -> None:
    rng = np.random.default_rng(0)
    for env_id in ("BipedalWalker-v3", "BipedalWalkerHardcore-v3"):
        try:
            import gymnasium as gym

            env = gym.make(env_id).unwrapped
            env.reset(seed=0)
            actions = rng.uniform(-1, 1, (20000, 4)).astype(np.float32)
            t = time.perf_counter()
            for a in actions:
                _, _, term, trunc, _ = env.step(a)
                if term or trunc:
                    env.reset()
            rate = len(actions) / (time.perf_counter() - t)
            print(json.dumps({"peer": "gymnasium", "env": env_id, "steps_per_s": rate}))
        except ImportError as e:
            print(json.dumps({"peer": "gymnasium", "skipped": str(e)}))
        try:
            import envpool

            env = envpool.make_gymnasium(env_id, num_envs=64, num_threads=threads, seed=0)
            env.reset()
            actions = rng.uniform(-1, 1, (300, 64, 4)).astype(np.float32)
            t = time.perf_counter()
            for a in actions:
                env.step(a)
            rate = actions.shape[0] * 64 / (time.perf_counter() - t)
            print(json.dumps({"peer": "envpool", "env": env_id, "num_envs": 64, "threads": threads,
                              "steps_per_s": rate}))
        except ImportError as e:
            print(json.dumps({"peer": "envpool", "skipped": str(e)}))


if __name__ == "__main__":
    threads = int(sys.argv[1]) if len(sys.argv) > 1 else 2
    if len(sys.argv) > 2 and sys.argv[2] == "bipedal":
        bipedal_rates(threads)
        sys.exit(0)
    for continuous in (False, True):
        mode = "continuous" if continuous else "discrete"
        try:
            print(json.dumps({"peer": "gymnasium", "mode": mode, "steps_per_s": gymnasium_rate(20000, continuous)}))
        except ImportError as e:
            print(json.dumps({"peer": "gymnasium", "skipped": str(e)}))
        try:
            rate = envpool_rate(400, 64, threads, continuous)
            print(json.dumps({"peer": "envpool", "mode": mode, "num_envs": 64, "threads": threads, "steps_per_s": rate}))
        except ImportError as e:
            print(json.dumps({"peer": "envpool", "skipped": str(e)}))
