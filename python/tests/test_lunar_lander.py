"""`lunar_lander` against Gymnasium's own LunarLander-v3 (the `box2d` 2.3.10 wheel).

The same episode is played in both: Gymnasium's reset draws (its 12 terrain heights and its
first push, drawn from the seed as its reset draws them) go to ours through
``reset(options=...)``, and both take the same actions. With the engines' dispersion off in
both, the observations must agree within 1e-4 at every step; with it on (Gymnasium's draws
there, gpugym's here), Gymnasium's heuristic controller must score the same on both.
"""

from __future__ import annotations

import numpy as np
import pytest

import gpugym

gym = pytest.importorskip("gymnasium")
box2d = pytest.importorskip("Box2D")
from gymnasium.envs.box2d.lunar_lander import SCALE, VIEWPORT_H, heuristic  # noqa: E402
from gymnasium.utils import seeding  # noqa: E402


class _NoDispersion:
    """Stands in for Gymnasium's generator after its reset: every dispersion draw is 0."""

    def uniform(self, low=0.0, high=1.0, size=None):
        return 0.0


class _Mode:
    """What Gymnasium's ``heuristic`` reads of its env: ``env.unwrapped.continuous``."""

    def __init__(self, continuous: bool):
        self.continuous = continuous
        self.unwrapped = self


def _draws(seed: int, wind: bool = False) -> dict:
    """The draws Gymnasium's reset takes from ``seed``, in its order (the wind's two phases
    last, when its wind is on)."""
    rng, _ = seeding.np_random(seed)
    heights = rng.uniform(0, VIEWPORT_H / SCALE / 2, size=(12,))
    force = [rng.uniform(-1000.0, 1000.0), rng.uniform(-1000.0, 1000.0)]
    out = {"heights": heights, "initial_force": force}
    if wind:
        out["wind_idx"] = int(rng.integers(-9999, 9999))
        out["torque_idx"] = int(rng.integers(-9999, 9999))
    return out


def _pair(seed: int, continuous: bool, dispersion: bool):
    theirs = gym.make("LunarLander-v3", continuous=continuous)
    obs_t, _ = theirs.reset(seed=seed)
    if not dispersion:
        theirs.unwrapped._np_random = _NoDispersion()
    ours = gpugym.make(
        "lunar_lander",
        backend="cpu",
        action_mode="continuous" if continuous else "discrete",
        dispersion=1.0 if dispersion else 0.0,
    )
    obs_o, _ = ours.reset(seed=seed, options=_draws(seed))
    return theirs, obs_t, ours, obs_o


def _replay(seed: int, continuous: bool, rng: np.random.Generator):
    """Play Gymnasium's heuristic (with a random action every 7th step) on Gymnasium and the
    same actions on ours: (steps, steps within 1e-4, steps within 1e-2, same end)."""
    theirs, obs_t, ours, obs_o = _pair(seed, continuous, dispersion=False)
    first4 = first2 = None
    steps = 0
    same_end = True
    for t in range(1000):
        d = float(np.max(np.abs(obs_o - obs_t)))
        if first4 is None and d > 1e-4:
            first4 = t
        if first2 is None and d > 1e-2:
            first2 = t
        a = heuristic(_Mode(continuous), obs_t)
        if t % 7 == 6:
            a = rng.uniform(-1, 1, 2).astype(np.float32) if continuous else int(rng.integers(0, 4))
        obs_t, _, term_t, trunc_t, _ = theirs.step(a)
        obs_o, _, term_o, trunc_o, _ = ours.step(a)
        steps += 1
        if (term_t or trunc_t) != (term_o or trunc_o) or term_t != term_o:
            same_end = False
            break
        if term_t or trunc_t:
            d = float(np.max(np.abs(obs_o - obs_t)))
            if first4 is None and d > 1e-4:
                first4 = steps
            if first2 is None and d > 1e-2:
                first2 = steps
            break
    theirs.close()
    within = lambda first: steps if first is None else first  # noqa: E731
    return steps, within(first4), within(first2), same_end


def test_replays_100_gymnasium_episodes_within_1e4():
    rng = np.random.default_rng(0)
    rows = [_replay(seed, continuous=seed % 2 == 1, rng=rng) for seed in range(100)]
    steps = sum(r[0] for r in rows)
    w4 = sum(r[1] for r in rows)
    w2 = sum(r[2] for r in rows)
    whole = sum(1 for r in rows if r[1] == r[0] and r[3])
    print(
        f"100 episodes (50 discrete, 50 continuous), {steps} steps: {w4} within 1e-4 of Gymnasium's "
        f"observations, {w2} within 1e-2; {whole} episodes within 1e-4 throughout and ending at the same step"
    )
    assert whole == 100, [i for i, r in enumerate(rows) if not (r[1] == r[0] and r[3])]


@pytest.mark.parametrize("continuous", [False, True])
def test_gymnasiums_heuristic_scores_the_same_here(continuous):
    """100 episodes each, the engines' dispersion on in both (each env's own draws), the same
    terrain and first push: the mean returns within 10 of each other."""
    returns = {"gymnasium": [], "gpugym": []}
    for seed in range(100):
        theirs, obs_t, ours, obs_o = _pair(seed, continuous, dispersion=True)
        for name, env, obs in (("gymnasium", theirs, obs_t), ("gpugym", ours, obs_o)):
            total = 0.0
            for _ in range(1000):
                obs, r, term, trunc, _ = env.step(heuristic(_Mode(continuous), obs))
                total += r
                if term or trunc:
                    break
            returns[name].append(total)
        theirs.close()
    g, o = np.array(returns["gymnasium"]), np.array(returns["gpugym"])
    print(
        f"heuristic, {'continuous' if continuous else 'discrete'}, 100 episodes: Gymnasium {g.mean():.1f} +- {g.std():.1f}, "
        f"gpugym {o.mean():.1f} +- {o.std():.1f}"
    )
    assert abs(g.mean() - o.mean()) < 10, (g.mean(), o.mean())


def test_replays_gymnasiums_wind_and_turbulence():
    """Wind on (power 15, turbulence 1.5): 20 episodes of the heuristic, dispersion off in
    both, Gymnasium's wind phases given to ours: within 1e-4 at every step, same ends."""
    worst, steps, ends = 0.0, 0, 0
    for seed in range(20):
        continuous = seed % 2 == 1
        kwargs = {"continuous": continuous, "enable_wind": True, "wind_power": 15.0, "turbulence_power": 1.5}
        theirs = gym.make("LunarLander-v3", **kwargs)
        obs_t, _ = theirs.reset(seed=seed)
        theirs.unwrapped._np_random = _NoDispersion()
        ours = gpugym.make(
            "lunar_lander",
            backend="cpu",
            action_mode="continuous" if continuous else "discrete",
            dispersion=0.0,
            enable_wind=True,
            wind_power=15.0,
            turbulence_power=1.5,
        )
        obs_o, _ = ours.reset(seed=seed, options=_draws(seed, wind=True))
        for _ in range(1000):
            worst = max(worst, float(np.max(np.abs(obs_o - obs_t))))
            a = heuristic(_Mode(continuous), obs_t)
            obs_t, _, term_t, trunc_t, _ = theirs.step(a)
            obs_o, _, term_o, trunc_o, _ = ours.step(a)
            steps += 1
            if term_t or trunc_t or term_o or trunc_o:
                worst = max(worst, float(np.max(np.abs(obs_o - obs_t))))
                ends += (term_t, trunc_t) == (term_o, trunc_o)
                break
        theirs.close()
    print(f"wind and turbulence, 20 episodes, {steps} steps: largest observation difference {worst:.2e}, {ends} same ends")
    assert worst <= 1e-4 and ends == 20, (worst, ends)


def test_reset_options_name_the_bad_key():
    env = gpugym.make("lunar_lander", backend="cpu")
    with pytest.raises(ValueError, match="options.heights"):
        env.reset(options={"heights": [1.0] * 11})
    with pytest.raises(ValueError, match="options.initial_force"):
        env.reset(options={"initial_force": [float("nan"), 0.0]})
    with pytest.raises(ValueError, match="options.wind"):
        env.reset(options={"wind": [1.0]})
    with pytest.raises(ValueError, match=r"options.wind_idx.*\[-9999, 9999\)"):
        env.reset(options={"wind_idx": 10000})
    with pytest.raises(ValueError, match="options.torque_idx"):
        env.reset(options={"torque_idx": 0.5})
    with pytest.raises(ValueError, match="takes no reset options"):
        gpugym.make("cartpole", backend="cpu").reset(options={"heights": [1.0]})


def test_the_continuous_id_makes_the_continuous_env():
    env = gym.make("gpugym/LunarLanderContinuous-v3", backend="cpu")
    assert env.action_space.shape == (2,)
    assert gym.make("gpugym/LunarLander-v3", backend="cpu").action_space.n == 4


def test_the_readme_lists_every_gymnasium_id():
    import pathlib
    import re

    readme = (pathlib.Path(__file__).resolve().parents[2] / "README.md").read_text()
    block = readme[readme.index("Ids: `gpugym/") : readme.index("`gpugym.sb3")]
    listed = {m if m.startswith("gpugym/") else f"gpugym/{m}" for m in re.findall(r"`((?:gpugym/)?[A-Za-z]+-v\d+)`", block)}
    assert listed == set(gpugym.ENV_IDS.values()) | set(gpugym.GYM_ALIASES), listed
