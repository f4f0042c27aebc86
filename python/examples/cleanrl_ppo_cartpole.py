"""PPO on gpugym's CartPole, in the shape of CleanRL's single-file ppo.py: the same loop
(rollout of num_steps over a vector env, GAE, clipped surrogate, minibatch epochs, annealed
learning rate) and its CartPole defaults, with the env made by ``gym.make_vec`` from
gpugym's registration instead of Gymnasium's SyncVectorEnv.

    pip install ./python torch
    python python/examples/cleanrl_ppo_cartpole.py [--total-timesteps 500000] [--seed 1]

It ends with a 100-episode evaluation of the greedy policy (mean return; CartPole's
"solved" is 475) and prints one JSON line with the results.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
from torch.distributions import Categorical

import gpugym  # noqa: F401  (registers gpugym/* with Gymnasium)


def layer(i: int, o: int, std: float = 2**0.5) -> nn.Linear:
    lin = nn.Linear(i, o)
    nn.init.orthogonal_(lin.weight, std)
    nn.init.constant_(lin.bias, 0.0)
    return lin


class Agent(nn.Module):
    def __init__(self, obs_dim: int, n_actions: int):
        super().__init__()
        self.critic = nn.Sequential(layer(obs_dim, 64), nn.Tanh(), layer(64, 64), nn.Tanh(), layer(64, 1, 1.0))
        self.actor = nn.Sequential(layer(obs_dim, 64), nn.Tanh(), layer(64, 64), nn.Tanh(), layer(64, n_actions, 0.01))

    def value(self, x):
        return self.critic(x)

    def act(self, x, action=None):
        dist = Categorical(logits=self.actor(x))
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action), dist.entropy(), self.critic(x)


def evaluate(agent: Agent, episodes: int, seed: int) -> float:
    """Mean return of the greedy policy over `episodes` episodes (one per instance)."""
    envs = gym.make_vec("gpugym/CartPole-v1", num_envs=episodes, backend="cpu", seed=seed + 10_000)
    obs, _ = envs.reset()
    returns = np.full(episodes, np.nan)
    while np.isnan(returns).any():
        with torch.no_grad():
            a = agent.actor(torch.as_tensor(obs)).argmax(-1).numpy()
        obs, _, term, trunc, info = envs.step(a)
        if info:
            first = info["_episode"] & np.isnan(returns)
            returns[first] = info["episode"]["r"][first]
    envs.close()
    return float(returns.mean())


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--total-timesteps", type=int, default=500_000)
    p.add_argument("--learning-rate", type=float, default=2.5e-4)
    p.add_argument("--num-envs", type=int, default=4)
    p.add_argument("--num-steps", type=int, default=128)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--gae-lambda", type=float, default=0.95)
    p.add_argument("--num-minibatches", type=int, default=4)
    p.add_argument("--update-epochs", type=int, default=4)
    p.add_argument("--clip-coef", type=float, default=0.2)
    p.add_argument("--ent-coef", type=float, default=0.01)
    p.add_argument("--vf-coef", type=float, default=0.5)
    p.add_argument("--max-grad-norm", type=float, default=0.5)
    p.add_argument("--eval-episodes", type=int, default=100)
    args = p.parse_args()
    batch_size = args.num_envs * args.num_steps
    minibatch = batch_size // args.num_minibatches
    iterations = args.total_timesteps // batch_size

    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.backends.cudnn.deterministic = True
    envs = gym.make_vec("gpugym/CartPole-v1", num_envs=args.num_envs, backend="cpu", seed=args.seed)
    obs_dim = envs.single_observation_space.shape[0]
    agent = Agent(obs_dim, envs.single_action_space.n)
    opt = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)

    obs = torch.zeros((args.num_steps, args.num_envs, obs_dim))
    actions = torch.zeros((args.num_steps, args.num_envs))
    logprobs = torch.zeros((args.num_steps, args.num_envs))
    rewards = torch.zeros((args.num_steps, args.num_envs))
    dones = torch.zeros((args.num_steps, args.num_envs))
    values = torch.zeros((args.num_steps, args.num_envs))

    start = time.time()
    step = 0
    recent: list[float] = []
    next_obs = torch.tensor(envs.reset(seed=args.seed)[0])
    next_done = torch.zeros(args.num_envs)
    for it in range(1, iterations + 1):
        frac = 1.0 - (it - 1.0) / iterations
        opt.param_groups[0]["lr"] = frac * args.learning_rate
        for t in range(args.num_steps):
            step += args.num_envs
            obs[t] = next_obs
            dones[t] = next_done
            with torch.no_grad():
                action, logprob, _, value = agent.act(next_obs)
            values[t] = value.flatten()
            actions[t] = action
            logprobs[t] = logprob
            o, r, term, trunc, info = envs.step(action.numpy())
            rewards[t] = torch.tensor(r)
            # gpugym returns views of its buffers: torch.tensor copies them.
            next_obs = torch.tensor(o)
            next_done = torch.as_tensor(term | trunc, dtype=torch.float32)
            if info:
                recent.extend(info["episode"]["r"][info["_episode"]].tolist())
                recent = recent[-100:]

        with torch.no_grad():
            next_value = agent.value(next_obs).reshape(1, -1)
            adv = torch.zeros_like(rewards)
            last = 0
            for t in reversed(range(args.num_steps)):
                if t == args.num_steps - 1:
                    nonterminal, nv = 1.0 - next_done, next_value
                else:
                    nonterminal, nv = 1.0 - dones[t + 1], values[t + 1]
                delta = rewards[t] + args.gamma * nv * nonterminal - values[t]
                adv[t] = last = delta + args.gamma * args.gae_lambda * nonterminal * last
            returns = adv + values

        b_obs, b_act = obs.reshape(-1, obs_dim), actions.reshape(-1)
        b_logp, b_adv = logprobs.reshape(-1), adv.reshape(-1)
        b_ret, b_val = returns.reshape(-1), values.reshape(-1)
        idx = np.arange(batch_size)
        for _ in range(args.update_epochs):
            np.random.shuffle(idx)
            for s in range(0, batch_size, minibatch):
                mb = idx[s:s + minibatch]
                _, newlogp, entropy, newv = agent.act(b_obs[mb], b_act.long()[mb])
                ratio = (newlogp - b_logp[mb]).exp()
                a = b_adv[mb]
                a = (a - a.mean()) / (a.std() + 1e-8)
                pg = torch.max(-a * ratio, -a * torch.clamp(ratio, 1 - args.clip_coef, 1 + args.clip_coef)).mean()
                newv = newv.view(-1)
                v_clip = b_val[mb] + torch.clamp(newv - b_val[mb], -args.clip_coef, args.clip_coef)
                v_loss = 0.5 * torch.max((newv - b_ret[mb]) ** 2, (v_clip - b_ret[mb]) ** 2).mean()
                loss = pg - args.ent_coef * entropy.mean() + args.vf_coef * v_loss
                opt.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                opt.step()
        if it % 20 == 0 or it == iterations:
            mean = np.mean(recent) if recent else float("nan")
            print(f"step {step:>7}  return(100 ep) {mean:6.1f}  SPS {int(step / (time.time() - start))}", flush=True)

    train_s = time.time() - start
    score = evaluate(agent, args.eval_episodes, args.seed)
    print(json.dumps({
        "example": "cleanrl_ppo_cartpole", "seed": args.seed, "total_timesteps": step,
        "train_seconds": round(train_s, 1), "sps": int(step / train_s),
        "train_return_last_100": round(float(np.mean(recent)), 1) if recent else None,
        "eval_greedy_mean_return": score, "eval_episodes": args.eval_episodes, "solved_475": score >= 475,
    }))
    envs.close()


if __name__ == "__main__":
    main()
