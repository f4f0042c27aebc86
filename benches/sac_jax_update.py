"""The peer of `cargo bench --bench offpolicy -- continuous_update`: one continuous SAC
update at Stable-Baselines3's benchmark sizes (batch 256, 256x256 ReLU MLPs, the planar
quadcopter's 6 observation floats and 2 actions), as CleanRL's `sac_continuous_action.py`
does it with `policy_frequency = 1`: twin critics against Polyak targets (tau 0.005) with the
next actions sampled from the current tanh-Gaussian actor, then one actor step through the
updated critics and one step of the learned entropy coefficient, Adam (optax) on each; jitted
in JAX. Two timings, as `dqn_jax_update.py`: `call` (one jitted update per Python call) and
`scan` (100 updates in one jitted `lax.scan`). Prints updates/s for each, best of 5.

    python3 benches/sac_jax_update.py
"""

import time

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

B, OBS, ACT, GAMMA, TAU = 256, 6, 2, 0.99, 0.005
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


class Actor(nn.Module):
    @nn.compact
    def __call__(self, x):
        x = nn.relu(nn.Dense(256)(x))
        x = nn.relu(nn.Dense(256)(x))
        mean = nn.Dense(ACT)(x)
        log_std = jnp.tanh(nn.Dense(ACT)(x))
        return mean, LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (log_std + 1.0)


class Critic(nn.Module):
    @nn.compact
    def __call__(self, x, a):
        x = jnp.concatenate([x, a], -1)
        x = nn.relu(nn.Dense(256)(x))
        x = nn.relu(nn.Dense(256)(x))
        return nn.Dense(1)(x)[:, 0]


actor, critic = Actor(), Critic()
k = jax.random.split(jax.random.PRNGKey(0), 4)
obs0, act0 = jnp.zeros((1, OBS)), jnp.zeros((1, ACT))
state = {
    "actor": actor.init(k[0], obs0),
    "q1": critic.init(k[1], obs0, act0),
    "q2": critic.init(k[2], obs0, act0),
    "log_alpha": jnp.log(jnp.asarray(0.2)),
}
state["t1"], state["t2"] = state["q1"], state["q2"]
q_tx, pi_tx, a_tx = optax.adam(1e-3), optax.adam(3e-4), optax.adam(1e-3)
opt = {
    "q": q_tx.init((state["q1"], state["q2"])),
    "pi": pi_tx.init(state["actor"]),
    "alpha": a_tx.init(state["log_alpha"]),
}
rng = np.random.default_rng(0)
batch = (
    jnp.asarray(rng.normal(size=(B, OBS)), jnp.float32),
    jnp.asarray(rng.uniform(-1, 1, size=(B, ACT)), jnp.float32),
    jnp.asarray(rng.normal(size=B), jnp.float32),
    jnp.asarray(rng.normal(size=(B, OBS)), jnp.float32),
    jnp.asarray(rng.integers(0, 2, B), jnp.float32),
)


def sample(params, obs, key):
    mean, log_std = actor.apply(params, obs)
    eps = jax.random.normal(key, mean.shape)
    x = mean + jnp.exp(log_std) * eps
    y = jnp.tanh(x)
    logp = -0.5 * eps**2 - log_std - 0.5 * jnp.log(2 * jnp.pi) - jnp.log(1.0 - y**2 + 1e-6)
    return y, logp.sum(-1)


def update(carry, batch):
    state, opt, key = carry
    key, k1, k2 = jax.random.split(key, 3)
    obs, act, rew, nxt, done = batch
    alpha = jnp.exp(state["log_alpha"])
    na, nlogp = sample(state["actor"], nxt, k1)
    t = jnp.minimum(critic.apply(state["t1"], nxt, na), critic.apply(state["t2"], nxt, na))
    y = rew + GAMMA * (1.0 - done) * (t - alpha * nlogp)

    def q_loss(qs):
        return ((critic.apply(qs[0], obs, act) - y) ** 2).mean() + ((critic.apply(qs[1], obs, act) - y) ** 2).mean()

    qs = (state["q1"], state["q2"])
    g = jax.grad(q_loss)(qs)
    upd, opt_q = q_tx.update(g, opt["q"])
    q1, q2 = optax.apply_updates(qs, upd)

    def pi_loss(p):
        a, logp = sample(p, obs, k2)
        q = jnp.minimum(critic.apply(q1, obs, a), critic.apply(q2, obs, a))
        return (alpha * logp - q).mean(), logp

    (_, logp), g = jax.value_and_grad(pi_loss, has_aux=True)(state["actor"])
    upd, opt_pi = pi_tx.update(g, opt["pi"])
    new_actor = optax.apply_updates(state["actor"], upd)
    logp = jax.lax.stop_gradient(logp)
    g = jax.grad(lambda la: (-jnp.exp(la) * (logp - ACT)).mean())(state["log_alpha"])
    upd, opt_a = a_tx.update(g, opt["alpha"])
    polyak = lambda t, q: jax.tree_util.tree_map(lambda a, b: TAU * b + (1 - TAU) * a, t, q)
    state = {
        "actor": new_actor,
        "q1": q1,
        "q2": q2,
        "t1": polyak(state["t1"], q1),
        "t2": polyak(state["t2"], q2),
        "log_alpha": optax.apply_updates(state["log_alpha"], upd),
    }
    return (state, {"q": opt_q, "pi": opt_pi, "alpha": opt_a}, key)


call = jax.jit(update)


@jax.jit
def scan100(carry, batch):
    def body(c, _):
        return update(c, batch), None

    c, _ = jax.lax.scan(body, carry, None, 100)
    return c


carry = (state, opt, jax.random.PRNGKey(1))
jax.block_until_ready(call(carry, batch))
jax.block_until_ready(scan100(carry, batch))
best_call = best_scan = 0.0
for _ in range(5):
    n = 300
    t0 = time.perf_counter()
    c = carry
    for _ in range(n):
        c = call(c, batch)
    jax.block_until_ready(c)
    best_call = max(best_call, n / (time.perf_counter() - t0))
    t0 = time.perf_counter()
    c = carry
    for _ in range(3):
        c = scan100(c, batch)
    jax.block_until_ready(c)
    best_scan = max(best_scan, 300 / (time.perf_counter() - t0))
print(f"jax {jax.__version__}, {jax.device_count()} CPU device(s)")
print(f"sac update (batch {B}, 256x256, jitted call): {best_call:.0f} updates/s")
print(f"sac update (batch {B}, 256x256, 100 per lax.scan): {best_scan:.0f} updates/s")
