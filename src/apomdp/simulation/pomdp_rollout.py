"""Monte-Carlo evaluation of a policy on a POMDP with the exact belief update.

Each run samples a start state from ``b0``, then repeatedly acts on the current belief, samples
the next state and an observation, collects the discounted reward and updates the belief with
Eq. 1. Runs are vectorised; beliefs of runs that took the same action are updated together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apomdp.core.model import TabularPOMDP
from apomdp.core.policy import AlphaVectorPolicy
from apomdp.errors import ValidationError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RolloutResult:
    """Mean discounted return with a 95 % confidence interval.

    Attributes
    ----------
    mean
        Mean discounted return over the runs.
    ci95
        Half-width of the normal-approximation 95 % confidence interval of the mean.
    std
        Standard deviation of the returns.
    runs, horizon
        Number of runs and steps per run.
    """

    mean: float
    ci95: float
    std: float
    runs: int
    horizon: int


def default_horizon(model: TabularPOMDP, tolerance: float = 1e-3) -> int:
    """Steps after which the discounted tail is below ``tolerance`` (at most 10,000)."""
    g = model.discount
    if g >= 1.0:
        raise ValidationError("discount", "a discounted return needs discount < 1")
    scale = float(np.abs(model.rewards).max()) / (1.0 - g)
    if scale == 0.0 or g == 0.0:
        return 1
    return int(min(10_000, max(1, math.ceil(math.log(tolerance / scale) / math.log(g)))))


def _sample_rows(cdf: FloatArray, u: FloatArray) -> NDArray[np.int64]:
    return np.asarray((cdf <= u[:, None]).sum(axis=1), dtype=np.int64).clip(0, cdf.shape[1] - 1)


def evaluate_policy(
    model: TabularPOMDP,
    policy: AlphaVectorPolicy,
    runs: int,
    seed: int = 0,
    horizon: int | None = None,
) -> RolloutResult:
    """Simulate ``policy`` on ``model`` ``runs`` times.

    Parameters
    ----------
    model
        The POMDP (``discount < 1``).
    policy
        An alpha-vector policy over the model's states.
    runs
        Number of independent runs (``>= 2``).
    seed
        Seed of the random generator.
    horizon
        Steps per run (default: until the discounted tail is below 1e-3).

    Returns
    -------
    RolloutResult
        Mean return and its 95 % confidence half-width.
    """
    if runs < 2:
        raise ValidationError("simulate", f"needs at least 2 runs, got {runs}")
    if policy.n_states != model.n_states:
        raise ValidationError("policy", f"has {policy.n_states} states, the model {model.n_states}")
    h = default_horizon(model) if horizon is None else int(horizon)
    rng = np.random.default_rng(seed)
    t, z, r = model.transitions, model.Z, model.rewards
    t_cdf = np.cumsum(t, axis=2)
    z_cdf = np.cumsum(z, axis=2)
    start_cdf = np.broadcast_to(np.cumsum(model.b0), (runs, model.n_states))
    state = _sample_rows(start_cdf, rng.random(runs))
    belief = np.broadcast_to(model.b0, (runs, model.n_states)).copy()
    total = np.zeros(runs)
    disc = 1.0
    for _ in range(h):
        action = np.asarray(policy.action(belief), dtype=np.int64)
        total += disc * r[state, action]
        nxt = _sample_rows(t_cdf[action, state], rng.random(runs))
        obs = _sample_rows(z_cdf[action, nxt], rng.random(runs))
        for a in np.unique(action):
            idx = np.flatnonzero(action == a)
            pred = belief[idx] @ t[a]
            post = pred * z[a][:, obs[idx]].T
            norm = post.sum(axis=1, keepdims=True)
            belief[idx] = post / np.where(norm > 0, norm, 1.0)
        state = nxt
        disc *= model.discount
    mean = float(total.mean())
    std = float(total.std(ddof=1))
    return RolloutResult(mean, 1.959964 * std / math.sqrt(runs), std, runs, h)
