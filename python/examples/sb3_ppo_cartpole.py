"""Stable-Baselines3's PPO on gpugym's CartPole through ``gpugym.sb3.Sb3VecEnv``, with the
RL Zoo's CartPole-v1 hyperparameters (8 envs, n_steps 32, 20 epochs, linear schedules).

    pip install ./python stable-baselines3
    python python/examples/sb3_ppo_cartpole.py [--timesteps 100000] [--seed 0]

Ends with SB3's ``evaluate_policy`` over 100 deterministic episodes and one JSON line.
"""

from __future__ import annotations

import argparse
import json
import time

from stable_baselines3 import PPO
from stable_baselines3.common.evaluation import evaluate_policy

from gpugym.sb3 import Sb3VecEnv


def linear(start: float):
    return lambda progress: progress * start


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--timesteps", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    venv = Sb3VecEnv("cartpole", num_envs=8, backend="cpu", seed=a.seed)
    model = PPO(
        "MlpPolicy", venv, n_steps=32, batch_size=256, gae_lambda=0.8, gamma=0.98, n_epochs=20,
        ent_coef=0.0, learning_rate=linear(1e-3), clip_range=linear(0.2), seed=a.seed, verbose=0, device="cpu",
    )
    t = time.time()
    model.learn(total_timesteps=a.timesteps)
    train_s = time.time() - t
    eval_env = Sb3VecEnv("cartpole", num_envs=10, backend="cpu", seed=a.seed + 10_000)
    mean, std = evaluate_policy(model, eval_env, n_eval_episodes=100, deterministic=True, warn=False)
    print(json.dumps({
        "example": "sb3_ppo_cartpole", "seed": a.seed, "timesteps": a.timesteps,
        "train_seconds": round(train_s, 1), "sps": int(a.timesteps / train_s),
        "eval_mean_return": float(mean), "eval_std": float(std), "solved_475": bool(mean >= 475),
    }))


if __name__ == "__main__":
    main()
