"""Monte-Carlo evaluation of a policy on a POMDP with the exact belief update.

Each run samples a start state from ``b0``, then repeatedly acts on the current belief, samples
the next state and an observation, collects the discounted reward and updates the belief with
Eq. 1. Runs are vectorised; beliefs of runs that took the same action are updated together.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError
from apomdp.policies.alpha_vectors import AlphaVectorPolicy
from apomdp.problem.model import TabularPOMDP
from apomdp.problem.sparse_model import SparsePOMDP

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Most ``runs x horizon x states`` one evaluation may cost (a few minutes at the ~10^7 belief
#: entries per second the vectorised update reaches on one core).
MAX_SIMULATION_WORK = 2 * 10**9
#: Most ``runs x (states + observations)`` one evaluation may hold (its per-run beliefs and
#: gathered rows take about 50 bytes per cell: about 800 MB at this limit).
MAX_SIMULATION_CELLS = 2**24
#: Seeds are integers in ``0..MAX_SEED`` (as everywhere else in the package).
MAX_SEED = 2**63 - 1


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


def default_horizon(model: TabularPOMDP | SparsePOMDP, tolerance: float = 1e-3) -> int:
    """Steps after which the discounted tail is strictly below ``tolerance`` (at most 10,000).

    The tail after ``H`` steps is at most ``gamma^H max|R| / (1 - gamma)``.
    """
    g = model.discount
    if g >= 1.0:
        raise ValidationError("discount", "a discounted return needs discount < 1")
    scale = float(np.abs(model.rewards).max()) / (1.0 - g)
    if scale == 0.0 or g == 0.0:
        return 1
    h = max(1, math.ceil(math.log(tolerance / scale) / math.log(g)))
    while h < 10_000 and g**h * scale >= tolerance:  # log(tol/scale)/log(g) was an integer
        h += 1
    return int(min(10_000, h))


def check_simulation(
    model: TabularPOMDP | SparsePOMDP, runs: int, seed: int = 0, horizon: int | None = None
) -> int:
    """Check an evaluation's size before it starts; return its horizon.

    Parameters
    ----------
    model
        The POMDP (``discount < 1`` unless ``horizon`` is given).
    runs
        Number of runs: at least 2, with ``runs x horizon x states`` at most
        :data:`MAX_SIMULATION_WORK` and ``runs x (states + observations)`` at most
        :data:`MAX_SIMULATION_CELLS`.
    seed
        An integer in ``0..MAX_SEED``.
    horizon
        Steps per run (default: :func:`default_horizon`).

    Returns
    -------
    int
        The horizon.

    Raises
    ------
    ValidationError
        Naming ``simulate``, ``seed`` or ``horizon`` and the limit.
    """
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 2:
        raise ValidationError("simulate", f"needs at least 2 runs, got {runs!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise ValidationError("seed", f"must be an integer in 0..{MAX_SEED} (2^63 - 1)")
    if horizon is None:
        h = default_horizon(model)
    elif isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
        raise ValidationError("horizon", f"must be an integer >= 1, got {horizon!r}")
    else:
        h = horizon
    s, o = model.n_states, model.n_observations
    most = max(1, min(MAX_SIMULATION_WORK // (h * s), MAX_SIMULATION_CELLS // (s + o)))
    work, cells = runs * h * s, runs * (s + o)
    if work > MAX_SIMULATION_WORK:
        raise ValidationError(
            "simulate",
            f"{runs} runs x horizon {h} x {s} states is {work:.3g} belief updates, over the "
            f"limit of {MAX_SIMULATION_WORK:.3g}: at most {most} runs for this model",
        )
    if cells > MAX_SIMULATION_CELLS:
        raise ValidationError(
            "simulate",
            f"{runs} runs x ({s} states + {o} observations) is {cells:.3g} cells, over the "
            f"memory limit of {MAX_SIMULATION_CELLS:.3g}: at most {most} runs for this model",
        )
    return h


def _sample_rows(cdf: FloatArray, u: FloatArray) -> NDArray[np.int64]:
    return np.asarray((cdf <= u[:, None]).sum(axis=1), dtype=np.int64).clip(0, cdf.shape[1] - 1)


def _sparse_sampler(model: SparsePOMDP) -> Callable[[IntArray, IntArray, FloatArray], IntArray]:
    """Next states of rows ``(a, s)`` from uniforms ``u``: the first successor whose
    cumulative probability within its row exceeds ``u`` (as :func:`_sample_rows` on a dense
    row), found in the model's CSR rows."""
    ptr, idx, val = model.csr()
    cum = np.cumsum(val)
    n_s = model.n_states

    def sample(action: IntArray, state: IntArray, u: FloatArray) -> IntArray:
        row = action * n_s + state
        lo, hi = ptr[row], ptr[row + 1]
        base = np.where(lo > 0, cum[np.maximum(lo - 1, 0)], 0.0)
        pos = np.clip(np.searchsorted(cum, base + u, side="right"), lo, hi - 1)
        return np.asarray(idx[pos], dtype=np.int64)

    return sample


def evaluate_policy(
    model: TabularPOMDP | SparsePOMDP,
    policy: AlphaVectorPolicy,
    runs: int,
    seed: int = 0,
    horizon: int | None = None,
) -> RolloutResult:
    """Simulate ``policy`` on ``model`` ``runs`` times.

    Parameters
    ----------
    model
        The POMDP (``discount < 1``); with sparse transitions each run's next state is drawn
        from its row's CSR entries and the beliefs are predicted through them (the same
        distributions, other draws than the dense model's).
    policy
        An alpha-vector policy over the model's states.
    runs
        Number of independent runs (``>= 2``; see :func:`check_simulation` for the limits).
    seed
        Seed of the random generator (``0..MAX_SEED``).
    horizon
        Steps per run (default: until the discounted tail is below 1e-3).

    Returns
    -------
    RolloutResult
        Mean return and its 95 % confidence half-width.

    Raises
    ------
    ValidationError
        If the evaluation is over the limits of :func:`check_simulation`, or the policy does
        not fit the model.
    """
    h = check_simulation(model, runs, seed, horizon)
    if policy.n_states != model.n_states:
        raise ValidationError("policy", f"has {policy.n_states} states, the model {model.n_states}")
    rng = np.random.default_rng(seed)
    z, r = model.Z, model.rewards
    successors: Callable[[IntArray, IntArray, FloatArray], IntArray]
    predict: Callable[[FloatArray, int], FloatArray]
    if isinstance(model, TabularPOMDP):
        t = model.transitions
        t_cdf = np.cumsum(t, axis=2)
        successors = lambda action, state, u: _sample_rows(t_cdf[action, state], u)  # noqa: E731
        predict = lambda beliefs, a: np.asarray(beliefs @ t[a], dtype=np.float64)  # noqa: E731
    else:
        successors = _sparse_sampler(model)
        predict = model.predict
    z_cdf = np.cumsum(z, axis=2)
    start_cdf = np.broadcast_to(np.cumsum(model.b0), (runs, model.n_states))
    state = _sample_rows(start_cdf, rng.random(runs))
    belief = np.broadcast_to(model.b0, (runs, model.n_states)).copy()
    total = np.zeros(runs)
    disc = 1.0
    for _ in range(h):
        action = np.asarray(policy.action(belief), dtype=np.int64)
        total += disc * r[state, action]
        nxt = successors(action, state, rng.random(runs))
        obs = _sample_rows(z_cdf[action, nxt], rng.random(runs))
        for a in np.unique(action):
            idx = np.flatnonzero(action == a)
            pred = predict(belief[idx], int(a))
            post = pred * z[a][:, obs[idx]].T
            norm = post.sum(axis=1, keepdims=True)
            belief[idx] = post / np.where(norm > 0, norm, 1.0)
        state = nxt
        disc *= model.discount
    peak = float(np.abs(total).max())
    if peak > 1e150:  # sums and squares could overflow: the same statistics on scaled returns
        mean = float((total / peak).mean()) * peak
        std = float((total / peak).std(ddof=1)) * peak
    else:
        mean = float(total.mean())
        std = float(total.std(ddof=1))
    return RolloutResult(mean, 1.959964 * std / math.sqrt(runs), std, runs, h)
