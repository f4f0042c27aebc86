"""Ray RLlib's PPO (new API stack) with gpugym's vector env inside every env runner.

    pip install ./python "ray[rllib]" torch
    python python/examples/rllib_ppo_cartpole.py                       # a local Ray cluster
    python python/examples/rllib_ppo_cartpole.py --address ray://HOST:10001 --env-runners 32

RLlib builds each env runner's env with ``gym.make_vec(..., vectorization_mode=
"vector_entry_point")``: the id ``gpugym:gpugym/CartPole-v1`` makes every runner import
gpugym (which registers it), and one runner steps ``--envs-per-runner`` instances as one
gpugym batch. RLlib's runners expect Gymnasium's NEXT_STEP autoreset, so the env is made
with ``autoreset_mode="next_step"`` (exact: the batch holds an instance for the step after
its episode ended), and with ``copy=True`` (RLlib keeps observations across steps). Scaling out is RLlib's: more runners, on more machines. Prints one JSON
line per iteration and a summary with the env steps per second sampled.
"""

from __future__ import annotations

import argparse
import json
import time

import ray
from ray.rllib.algorithms.ppo import PPOConfig


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--address", default=None, help="a Ray cluster to join (default: start a local one)")
    p.add_argument("--env-runners", type=int, default=1)
    p.add_argument("--envs-per-runner", type=int, default=16)
    p.add_argument("--iterations", type=int, default=40)
    p.add_argument("--stop-return", type=float, default=475.0)
    p.add_argument("--backend", default="cpu", help="gpugym backend inside each runner: cpu, gpu or auto")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    ray.init(address=a.address, include_dashboard=False, log_to_driver=False)
    config = (
        PPOConfig()
        .environment(
            "gpugym:gpugym/CartPole-v1",
            # copy=True: RLlib keeps each step's observations in its episodes, and gpugym's
            # default arrays are views that the next step overwrites.
            env_config={"backend": a.backend, "autoreset_mode": "next_step", "copy": True},
        )
        .env_runners(
            num_env_runners=a.env_runners,
            num_envs_per_env_runner=a.envs_per_runner,
            gym_env_vectorize_mode="vector_entry_point",
        )
        .training(lr=3e-4, gamma=0.99, train_batch_size_per_learner=4000, minibatch_size=256, num_epochs=10)
        .debugging(seed=a.seed)
    )
    algo = config.build_algo()
    start = time.time()
    sampled, best = 0, float("-inf")
    ret = float("nan")
    for it in range(1, a.iterations + 1):
        r = algo.train()
        runners = r["env_runners"]
        sampled = int(runners.get("num_env_steps_sampled_lifetime", sampled))
        ret = float(runners.get("episode_return_mean", float("nan")))
        best = max(best, ret) if ret == ret else best
        print(json.dumps({"iteration": it, "env_steps": sampled, "episode_return_mean": ret,
                          "seconds": round(time.time() - start, 1)}), flush=True)
        if ret >= a.stop_return:
            break
    secs = time.time() - start
    print(json.dumps({
        "example": "rllib_ppo_cartpole", "env_runners": a.env_runners, "envs_per_runner": a.envs_per_runner,
        "iterations": it, "env_steps": sampled, "seconds": round(secs, 1),
        "env_steps_per_sec": int(sampled / secs), "episode_return_mean": ret, "best_return_mean": best,
    }))
    algo.stop()
    ray.shutdown()


if __name__ == "__main__":
    main()
