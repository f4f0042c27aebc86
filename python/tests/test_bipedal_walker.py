"""`bipedal_walker` against Gymnasium's own BipedalWalker-v3 and BipedalWalkerHardcore-v3 (the
`box2d` 2.3.10 wheel).

The same episode is played in both: Gymnasium's course (`terrain_y`, and on the hardcore course
its obstacle polygons) and its first push, drawn from its seed by its own reset, go to ours
through ``reset(options=...)``, and both take the
same float32 actions, Gymnasium's ``BipedalWalkerHeuristics`` controller (deciding on
Gymnasium's observations) or uniform random ones. Each Gymnasium episode runs in a fresh
world, as ``gym.make`` builds one: Box2D numbers its broad-phase proxies in creation order
there, and that order is the contacts' order in the solver. The test reports, per policy, for
how many steps the observations stay within 1e-4 and within 1e-2, and the returns side by
side.
"""

from __future__ import annotations

import numpy as np
import pytest

import gpugym

gym = pytest.importorskip("gymnasium")
box2d = pytest.importorskip("Box2D")
from gymnasium.envs.box2d.bipedal_walker import (  # noqa: E402
    INITIAL_RANDOM,
    BipedalWalker,
    BipedalWalkerHeuristics,
)
from gymnasium.utils import seeding  # noqa: E402

EPISODES = 50  # per policy and course
LIMITS = {False: 1600, True: 2000}  # Gymnasium's TimeLimits: BipedalWalker-v3, -Hardcore-v3


class _Recorder:
    """Gymnasium's generator, keeping the first push its reset draws (``uniform(-5, 5)``)."""

    def __init__(self, g):
        self.g = g
        self.force = None

    def uniform(self, low=0.0, high=1.0, size=None):
        v = self.g.uniform(low, high, size)
        if size is None and (low, high) == (-INITIAL_RANDOM, INITIAL_RANDOM):
            self.force = float(v)
        return v

    def __getattr__(self, name):
        return getattr(self.g, name)


def _obstacles(env) -> list:
    """The course's static polygons in creation order (Gymnasium keeps its terrain reversed)."""
    out = []
    for body in reversed(env.terrain):
        shape = body.fixtures[0].shape
        if isinstance(shape, box2d.b2PolygonShape):
            out.append([[float(x), float(y)] for x, y in shape.vertices])
    return out


def _gymnasium_episode(seed: int, policy: str, hardcore: bool) -> dict:
    env = BipedalWalker(hardcore=hardcore)
    rec = _Recorder(seeding.np_random(seed)[0])
    env._np_random = rec  # reset() without a seed draws from it
    obs, _ = env.reset()
    ep = {"terrain_y": [float(y) for y in env.terrain_y], "obstacles": _obstacles(env), "force": rec.force,
          "obs": [obs], "actions": [], "rewards": [], "terminated": False}
    heuristic = BipedalWalkerHeuristics()
    rng = np.random.default_rng(10_000 + seed)
    for _ in range(LIMITS[hardcore]):
        a = heuristic.step_heuristic(obs) if policy == "heuristic" else rng.uniform(-1.0, 1.0, 4)
        a = np.asarray(a, dtype=np.float32)
        obs, r, terminated, _, _ = env.step(a)
        ep["actions"].append(a)
        ep["obs"].append(obs)
        ep["rewards"].append(float(r))
        if terminated:
            ep["terminated"] = True
            break
    env.close()
    return ep


def _ours(ep: dict, hardcore: bool):
    env = gpugym.make("bipedal_walker", backend="cpu", hardcore=hardcore)
    options = {"terrain_y": ep["terrain_y"], "initial_force": ep["force"]}
    if hardcore:
        options["obstacles"] = ep["obstacles"]
    obs, _ = env.reset(options=options)
    seen, rewards, terminated, truncated = [obs], [], False, False
    for a in ep["actions"]:
        obs, r, terminated, truncated, _ = env.step(a)
        seen.append(obs)
        rewards.append(r)
        if terminated or truncated:
            break
    return seen, rewards, terminated, truncated


@pytest.fixture(scope="module")
def played():
    out = {}
    for hardcore, policy in [(False, "heuristic"), (False, "random"), (True, "heuristic"), (True, "random")]:
        rows = []
        for seed in range(EPISODES):
            ep = _gymnasium_episode(seed, policy, hardcore)
            seen, rewards, terminated, truncated = _ours(ep, hardcore)
            n = min(len(seen), len(ep["obs"]))
            diff = np.array([np.max(np.abs(seen[i] - ep["obs"][i])) for i in range(n)])
            within = lambda tol: int(np.argmax(diff > tol)) if (diff > tol).any() else n  # noqa: E731
            rows.append({
                "seed": seed, "steps": len(ep["actions"]), "ours": len(seen) - 1, "within_1e4": within(1e-4),
                "within_1e2": within(1e-2), "max_diff": float(diff.max()),
                "reward_diff": float(np.max(np.abs(np.array(rewards[:n - 1]) - np.array(ep["rewards"][:n - 1])))),
                "gym_return": sum(ep["rewards"]), "our_return": float(sum(rewards)),
                "gym_end": ep["terminated"], "our_end": (terminated, truncated), "obstacles": len(ep["obstacles"]),
            })
        out[(hardcore, policy)] = rows
    for (hardcore, policy), rows in out.items():
        steps = sum(r["steps"] for r in rows)
        print(f"\n{'hardcore' if hardcore else 'normal'} {policy}: {len(rows)} episodes, {steps} steps; within 1e-4: {sum(r['within_1e4'] - 1 for r in rows)}"
              f" steps, within 1e-2: {sum(r['within_1e2'] - 1 for r in rows)}; largest difference"
              f" {max(r['max_diff'] for r in rows):.2e}, reward {max(r['reward_diff'] for r in rows):.2e};"
              f" returns: Gymnasium {np.mean([r['gym_return'] for r in rows]):.1f} +- {np.std([r['gym_return'] for r in rows]):.1f},"
              f" gpugym {np.mean([r['our_return'] for r in rows]):.1f} +- {np.std([r['our_return'] for r in rows]):.1f}")
    return out


@pytest.mark.parametrize("hardcore", [False, True], ids=["normal", "hardcore"])
@pytest.mark.parametrize("policy", ["heuristic", "random"])
def test_bipedal_walker_plays_gymnasiums_episodes_step_for_step(played, policy, hardcore):
    rows = played[(hardcore, policy)]
    limit = LIMITS[hardcore]
    assert sum(r["steps"] for r in rows) > (2000 if policy == "random" else 5000), "long enough to mean something"
    if hardcore:
        assert all(r["obstacles"] > 0 for r in rows), "every hardcore course has obstacles"
    for r in rows:
        # Every observation within 1e-4 of Gymnasium's, to the episode's end (the same end).
        assert r["within_1e4"] == r["ours"] + 1 == r["steps"] + 1, r
        assert r["reward_diff"] <= 1e-4, r
        assert r["our_end"][0] == r["gym_end"], r
        assert r["our_end"][1] == (not r["gym_end"] and r["steps"] == limit), r
        assert abs(r["gym_return"] - r["our_return"]) <= 1e-3 * max(1.0, abs(r["gym_return"])), r
    if policy == "heuristic" and not hardcore:
        # Gymnasium's controller walks some courses to the end and falls on others.
        assert max(r["gym_return"] for r in rows) > 250 and min(r["gym_return"] for r in rows) < 0


def test_bipedal_walker_reset_options_are_checked():
    env = gpugym.make("bipedal_walker", backend="cpu")
    with pytest.raises(ValueError, match="options.terrain_y"):
        env.reset(options={"terrain_y": [3.0] * 199})
    with pytest.raises(ValueError, match="options.initial_force"):
        env.reset(options={"initial_force": 9.0})
    with pytest.raises(ValueError, match="options.hardcore"):
        env.reset(options={"hardcore": True})
    with pytest.raises(ValueError, match="options.obstacles"):
        env.reset(options={"obstacles": [[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]]})
