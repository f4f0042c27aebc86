"""gymnax CartPole-v1 steps/s on the CPU, the way gymnax is meant to run: `jax.jit` of a
`jax.lax.scan` over steps of a `jax.vmap`-ed step (auto-reset included), random actions
drawn inside the scan. Prints one JSON line per batch size. Used by
`benches/state_vs_gymnax.sh`; needs `pip install gymnax` (skipped there when missing)."""

import json
import sys
import time

import gymnax
import jax
import jax.numpy as jnp


def rate(n: int, steps: int, repeats: int) -> float:
    env, params = gymnax.make("CartPole-v1")
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    _, state = jax.vmap(env.reset, in_axes=(0, None))(keys, params)
    step = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    @jax.jit
    def run(key, state):
        def body(carry, _):
            key, state = carry
            key, k_act, k_step = jax.random.split(key, 3)
            actions = jax.random.randint(k_act, (n,), 0, 2)
            _, state, reward, terminated, truncated, _ = step(jax.random.split(k_step, n), state, actions, params)
            return (key, state), reward.sum() + terminated.sum() + truncated.sum()

        (key, state), out = jax.lax.scan(body, (key, state), None, length=steps)
        return key, state, out.sum()

    key = jax.random.PRNGKey(1)
    jax.block_until_ready(run(key, state))  # compile
    best = 0.0
    for _ in range(repeats):
        t = time.perf_counter()
        key, state, total = run(key, state)
        jax.block_until_ready(total)
        best = max(best, n * steps / (time.perf_counter() - t))
    return best


if __name__ == "__main__":
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    for n in [int(x) for x in (sys.argv[2:] or ["4096", "65536"])]:
        print(json.dumps({"peer": "gymnax", "env": "CartPole-v1", "num_envs": n, "steps_per_s": rate(n, steps, 5)}))
