"""Steps/s of gpugym's Gymnasium vector env beside the same batch driven from Rust.

    python -m gpugym.bench [--num-envs 4096] [--steps 200] [--backend cpu] [--envs cartpole,moon,pixel_lander]
                           [--peers]

For every env, two batches of the same size and seed take the same number of steps with
random actions (a few pre-drawn action sets, cycled, as ``gpugym bench`` does): one through
``GpugymVectorEnv.step`` (actions converted, info dicts built for finished episodes, pixel
stacks gathered), one in a Rust loop (``Batch.bench_rust``: the batch step, and in pixel
mode the same stack gather; ``rust, no gather`` is ``gpugym bench``'s own loop). Runs
alternate and the best of ``--repeats`` is kept. ``--peers`` adds EnvPool and gymnax
CartPole at the same N where they are installed.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import gpugym

ACTION_SETS = 8


def action_sets(env: gpugym.GpugymVectorEnv, seed: int) -> list[np.ndarray]:
    env.action_space.seed(seed)
    return [env.action_space.sample() for _ in range(ACTION_SETS)]


def python_rate(env: gpugym.GpugymVectorEnv, steps: int, warmup: int, seed: int) -> float:
    sets = action_sets(env, seed)
    env.reset(seed=seed)
    for i in range(warmup):
        env.step(sets[i % ACTION_SETS])
    t = time.perf_counter()
    for i in range(steps):
        env.step(sets[i % ACTION_SETS])
    return env.num_envs * steps / (time.perf_counter() - t)


def rust_rate(env: gpugym.GpugymVectorEnv, steps: int, warmup: int, seed: int, gather: bool) -> float:
    env.reset(seed=seed)
    return env.num_envs * steps / env.batch.bench_rust(steps, warmup, seed, gather)


def envpool_rate(n: int, steps: int) -> float | None:
    try:
        import envpool
    except ImportError:
        return None
    e = envpool.make("CartPole-v1", env_type="gymnasium", num_envs=n, num_threads=0)
    e.reset()
    a = np.random.default_rng(0).integers(0, 2, size=(ACTION_SETS, n))
    for i in range(10):
        e.step(a[i % ACTION_SETS])
    t = time.perf_counter()
    for i in range(steps):
        e.step(a[i % ACTION_SETS])
    return n * steps / (time.perf_counter() - t)


def gymnax_rate(n: int, steps: int) -> float | None:
    try:
        import gymnax
        import jax
    except ImportError:
        return None
    env, params = gymnax.make("CartPole-v1")
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    obs, state = jax.vmap(env.reset, in_axes=(0, None))(keys, params)
    step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
    a = jax.numpy.asarray(np.random.default_rng(0).integers(0, 2, size=(ACTION_SETS, n)))
    out = step(keys, state, a[0], params)
    jax.block_until_ready(out)
    t = time.perf_counter()
    for i in range(steps):
        out = step(keys, state, a[i % ACTION_SETS], params)
        state = out[1]
    jax.block_until_ready(out)
    return n * steps / (time.perf_counter() - t)


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(prog="python -m gpugym.bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--num-envs", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=None, help="steps per timed run (default: 1000 state, 100 pixels)")
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--backend", default="cpu", choices=["auto", "cpu", "gpu"])
    ap.add_argument("--envs", default="cartpole,moon,lander,dino,pixel_lander")
    ap.add_argument("--obs", default=None, choices=["state", "pixels"], help="default: each env's own")
    ap.add_argument("--peers", action="store_true", help="EnvPool and gymnax CartPole too, where installed")
    ap.add_argument("--json", action="store_true", help="one JSON object per line instead of the table")
    a = ap.parse_args(argv)
    rows = []
    for name in a.envs.split(","):
        env = gpugym.make_vec(name, num_envs=a.num_envs, backend=a.backend, obs=a.obs, seed=0)
        steps = a.steps or (100 if env.batch.obs_mode == "pixels" else 1000)
        py, rs, raw = 0.0, 0.0, 0.0
        for _ in range(a.repeats):
            py = max(py, python_rate(env, steps, a.warmup, 0))
            rs = max(rs, rust_rate(env, steps, a.warmup, 0, True))
            if env.batch.obs_mode == "pixels":
                raw = max(raw, rust_rate(env, steps, a.warmup, 0, False))
        row = {
            "env": name, "obs": env.batch.obs_mode, "num_envs": a.num_envs, "backend": env.backend,
            "python_steps_per_sec": py, "rust_steps_per_sec": rs, "python_over_rust": py / rs,
        }
        if raw:
            row["rust_no_gather_steps_per_sec"] = raw
            row["python_over_rust_no_gather"] = py / raw
        rows.append(row)
        env.close()
    if a.peers:
        for peer, fn in (("envpool", envpool_rate), ("gymnax", gymnax_rate)):
            rate = fn(a.num_envs, a.steps or 1000)
            rows.append({"env": "cartpole", "obs": "state", "num_envs": a.num_envs, "backend": peer,
                         "python_steps_per_sec": rate})
    if a.json:
        for r in rows:
            print(json.dumps(r))
        return rows
    print(f"{'env':<14}{'obs':<8}{'N':>7}  {'python':>10}  {'rust':>10}  {'py/rust':>7}  backend")
    for r in rows:
        def m(v):
            return f"{v / 1e6:8.2f} M" if v else "       n/a"
        ratio = f"{r['python_over_rust']:7.2f}" if "python_over_rust" in r else "       "
        print(f"{r['env']:<14}{r['obs']:<8}{r['num_envs']:>7}  {m(r['python_steps_per_sec'])}  "
              f"{m(r.get('rust_steps_per_sec'))}  {ratio}  {r['backend']}")
        if "rust_no_gather_steps_per_sec" in r:
            print(f"{'':<14}{'':<8}{'':>7}  {'':>10}  {m(r['rust_no_gather_steps_per_sec'])}  "
                  f"{r['python_over_rust_no_gather']:7.2f}  rust, no gather (gpugym bench's loop)")
    return rows


if __name__ == "__main__":
    main()
