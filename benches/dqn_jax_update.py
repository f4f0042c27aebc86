"""The peer of `cargo bench --bench offpolicy -- dqn_flex`: one DQN gradient update at
CleanRL's `dqn.py` sizes (CartPole's 4 floats, a 120x84 ReLU Q-network, batch 128, MSE TD
loss against a target network, Adam lr 2.5e-4), jitted in JAX with optax. Two timings:
`call` runs the jitted update once per Python call (a training loop that dispatches each
update), `scan` runs 100 updates inside one jitted `lax.scan` (PureJaxRL's whole-loop style,
no dispatch between updates). Prints updates/s for each, best of 5.

    python3 benches/dqn_jax_update.py
"""

import time

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

B, OBS, ACTIONS, GAMMA = 128, 4, 2, 0.99


class QNet(nn.Module):
    @nn.compact
    def __call__(self, x):
        x = nn.relu(nn.Dense(120)(x))
        x = nn.relu(nn.Dense(84)(x))
        return nn.Dense(ACTIONS)(x)


net = QNet()
tx = optax.adam(2.5e-4)
key = jax.random.PRNGKey(0)
params = net.init(key, jnp.zeros((1, OBS)))
target = params
opt = tx.init(params)
rng = np.random.default_rng(0)
batch = (
    jnp.asarray(rng.normal(size=(B, OBS)), jnp.float32),
    jnp.asarray(rng.integers(0, ACTIONS, B)),
    jnp.asarray(rng.normal(size=B), jnp.float32),
    jnp.asarray(rng.normal(size=(B, OBS)), jnp.float32),
    jnp.asarray(rng.integers(0, 2, B), jnp.float32),
)


def update(params, opt, target, batch):
    obs, act, rew, nxt, done = batch
    y = rew + GAMMA * (1.0 - done) * net.apply(target, nxt).max(-1)

    def loss(p):
        q = jnp.take_along_axis(net.apply(p, obs), act[:, None], 1)[:, 0]
        return ((q - y) ** 2).mean()

    g = jax.grad(loss)(params)
    upd, opt = tx.update(g, opt)
    return optax.apply_updates(params, upd), opt


call = jax.jit(update)


@jax.jit
def scan100(params, opt, target, batch):
    def body(c, _):
        return update(*c, target, batch), None

    (params, opt), _ = jax.lax.scan(body, (params, opt), None, 100)
    return params, opt


p, o = call(params, opt, target, batch)
jax.block_until_ready(scan100(params, opt, target, batch))
best_call = best_scan = 0.0
for _ in range(5):
    n = 2000
    t0 = time.perf_counter()
    p, o = params, opt
    for _ in range(n):
        p, o = call(p, o, target, batch)
    jax.block_until_ready(p)
    best_call = max(best_call, n / (time.perf_counter() - t0))
    t0 = time.perf_counter()
    p, o = params, opt
    for _ in range(20):
        p, o = scan100(p, o, target, batch)
    jax.block_until_ready(p)
    best_scan = max(best_scan, 2000 / (time.perf_counter() - t0))
print(f"jax {jax.__version__} dqn update (batch {B}, 120x84): call {best_call:.0f} updates/s, scan {best_scan:.0f} updates/s")
