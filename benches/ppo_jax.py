"""The peer of `configs/ppo_cartpole_cleanrl.toml`: PPO on gymnax's CartPole-v1 with CleanRL's
`ppo.py` settings (4 envs x 128 steps, 4 epochs x 4 minibatches, 500k steps, 64x64 tanh
actor and critic with orthogonal init, Adam eps 1e-5 with the learning rate annealed to 0,
global-norm clip 0.5, clipped value loss), the whole training loop in one `jax.jit` the way
PureJaxRL writes it (rollouts by `lax.scan` over a `vmap`ped env, GAE by a reversed scan).
A truncated episode ends like a terminated one here (PureJaxRL's way); the gpugym config
bootstraps it from the final observation's value. The arithmetic is the same.

Prints the first call's wall time (compilation + run), the second call's (run only) and the
greedy policy's mean return over 100 episodes of the second run's final parameters.

    python3 benches/ppo_jax.py [--seed S] [--timesteps N]

XLA's CPU client uses every core the process may run on (taskset limits it).
"""

import argparse
import sys
import time

ap = argparse.ArgumentParser()
ap.add_argument("--seed", type=int, default=1)
ap.add_argument("--timesteps", type=int, default=500_000)
args = ap.parse_args()
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import flax.linen as nn  # noqa: E402
import optax  # noqa: E402
import gymnax  # noqa: E402
import numpy as np  # noqa: E402

NUM_ENVS, NUM_STEPS, EPOCHS, MINIBATCHES = 4, 128, 4, 4
LR, GAMMA, LAMBDA, CLIP, ENT, VF, MAX_GRAD = 2.5e-4, 0.99, 0.95, 0.2, 0.01, 0.5, 0.5
BATCH = NUM_ENVS * NUM_STEPS
UPDATES = args.timesteps // BATCH


class ActorCritic(nn.Module):
    actions: int

    @nn.compact
    def __call__(self, x):
        def mlp(out, gain):
            h = x
            for _ in range(2):
                h = nn.tanh(nn.Dense(64, kernel_init=nn.initializers.orthogonal(np.sqrt(2)))(h))
            return nn.Dense(out, kernel_init=nn.initializers.orthogonal(gain))(h)

        return mlp(self.actions, 0.01), mlp(1, 1.0)[..., 0]


env, env_params = gymnax.make("CartPole-v1")
net = ActorCritic(env.action_space(env_params).n)
schedule = lambda count: LR * (1.0 - (count // (MINIBATCHES * EPOCHS)) / UPDATES)  # noqa: E731
tx = optax.chain(optax.clip_by_global_norm(MAX_GRAD), optax.adam(schedule, eps=1e-5))


def train(key):
    key, k_init, k_reset = jax.random.split(key, 3)
    params = net.init(k_init, jnp.zeros(env.observation_space(env_params).shape))
    opt = tx.init(params)
    obs, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k_reset, NUM_ENVS), env_params)

    def env_step(carry, _):
        params, obs, state, key = carry
        key, k_act, k_step = jax.random.split(key, 3)
        logits, value = net.apply(params, obs)
        action = jax.random.categorical(k_act, logits)
        logp = jax.nn.log_softmax(logits)[jnp.arange(NUM_ENVS), action]
        # gymnax 1.x: (obs, state, reward, terminated, truncated, info), auto-reset.
        obs2, state, reward, term, trunc, _ = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
            jax.random.split(k_step, NUM_ENVS), state, action, env_params
        )
        done = jnp.logical_or(term, trunc).astype(jnp.float32)
        return (params, obs2, state, key), (obs, action, logp, value, reward, done)

    def loss_fn(params, mb):
        obs, action, old_logp, old_v, adv, ret = mb
        logits, v = net.apply(params, obs)
        logp_all = jax.nn.log_softmax(logits)
        logp = jnp.take_along_axis(logp_all, action[:, None], 1)[:, 0]
        ratio = jnp.exp(logp - old_logp)
        adv = (adv - adv.mean()) / (adv.std(ddof=1) + 1e-8)
        pg = jnp.maximum(-adv * ratio, -adv * jnp.clip(ratio, 1 - CLIP, 1 + CLIP)).mean()
        v_clipped = old_v + jnp.clip(v - old_v, -CLIP, CLIP)
        v_loss = 0.5 * jnp.maximum((v - ret) ** 2, (v_clipped - ret) ** 2).mean()
        entropy = -(jnp.exp(logp_all) * logp_all).sum(-1).mean()
        return pg - ENT * entropy + VF * v_loss

    def update(carry, _):
        params, opt, obs, state, key = carry
        (params, obs, state, key), traj = jax.lax.scan(env_step, (params, obs, state, key), None, NUM_STEPS)
        t_obs, t_act, t_logp, t_v, t_rew, t_done = traj
        _, last_v = net.apply(params, obs)

        def gae(carry, x):
            next_adv, next_v = carry
            rew, v, done = x
            nonterminal = 1.0 - done
            delta = rew + GAMMA * next_v * nonterminal - v
            adv = delta + GAMMA * LAMBDA * nonterminal * next_adv
            return (adv, v), adv

        _, adv = jax.lax.scan(gae, (jnp.zeros(NUM_ENVS), last_v), (t_rew, t_v, t_done), reverse=True)
        flat = lambda x: x.reshape((BATCH,) + x.shape[2:])  # noqa: E731
        batch = tuple(map(flat, (t_obs, t_act, t_logp, t_v, adv, adv + t_v)))

        def epoch(carry, _):
            params, opt, key = carry
            key, k = jax.random.split(key)
            perm = jax.random.permutation(k, BATCH)
            mbs = jax.tree.map(lambda x: x[perm].reshape((MINIBATCHES, -1) + x.shape[1:]), batch)

            def minibatch(carry, mb):
                params, opt = carry
                grads = jax.grad(loss_fn)(params, mb)
                upd, opt = tx.update(grads, opt)
                return (optax.apply_updates(params, upd), opt), None

            (params, opt), _ = jax.lax.scan(minibatch, (params, opt), mbs)
            return (params, opt, key), None

        (params, opt, key), _ = jax.lax.scan(epoch, (params, opt, key), None, EPOCHS)
        return (params, opt, obs, state, key), None

    (params, *_), _ = jax.lax.scan(update, (params, opt, obs, state, key), None, UPDATES)
    return params


def evaluate(params, episodes=100):
    @jax.jit
    def episode(key):
        key, k = jax.random.split(key)
        obs, state = env.reset(k, env_params)

        def step(carry):
            obs, state, key, ret, done = carry
            key, k = jax.random.split(key)
            logits, _ = net.apply(params, obs)
            obs, state, r, term, trunc, _ = env.step(k, state, jnp.argmax(logits), env_params)
            return obs, state, key, ret + r, jnp.logical_or(term, trunc)

        carry = jax.lax.while_loop(lambda c: ~c[4], step, (obs, state, key, 0.0, False))
        return carry[3]

    keys = jax.random.split(jax.random.PRNGKey(1000 + args.seed), episodes)
    return float(np.mean([episode(k) for k in keys]))


train_jit = jax.jit(train)
key = jax.random.PRNGKey(args.seed)
t0 = time.perf_counter()
jax.block_until_ready(train_jit(key))
first = time.perf_counter() - t0
t0 = time.perf_counter()
params = jax.block_until_ready(train_jit(key))
run = time.perf_counter() - t0
print(
    f"jax {jax.__version__} ppo cartpole: {args.timesteps} steps, run {run:.2f} s, "
    f"with compilation {first:.2f} s, greedy return {evaluate(params):.1f} (100 episodes)",
    flush=True,
)
sys.exit(0)
