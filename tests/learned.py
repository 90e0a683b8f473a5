"""Shared test models for the exploration tests: a small learned model with its SVR by hand,
and an independent Q-value iteration."""

import numpy as np

from apomdp.learning.counts import TransitionCounts


def value_iteration(t, r, gamma, tol=1e-13):
    """Independent Q-value iteration: ``t[a, s, s']`` (rows may be sub-stochastic), ``r[s, a]``."""
    q = np.zeros_like(r)
    for _ in range(100_000):
        new = r + gamma * np.einsum("ast,t->sa", t, q.max(axis=1))
        if np.abs(new - q).max() < tol:
            return new
        q = new
    raise AssertionError("value iteration did not converge")


# A small learned model: 3 states, 2 actions, prior 1e-3.
# Samples: (s=0, a=0) -> 1, 1, 2, 1 (n = 4), (s=1, a=1) -> 0 (n = 1); other pairs unvisited.
V = np.array([1.0, 2.0, 4.0])
PRIOR = 1e-3


def small_counts():
    c = TransitionCounts(3, 2, prior=PRIOR)
    c.record([0, 0, 0, 0, 1], [0, 0, 0, 0, 1], [1, 1, 2, 1, 0])
    return c


def hand_svr():
    """``sum_s' P(s'|s,a) V(s') - V(s)`` with ``P = (prior + N) / (3 prior + n)``, by hand."""
    n = np.zeros((3, 2, 3))
    n[0, 0] = [0, 3, 1]
    n[1, 1] = [1, 0, 0]
    p = (PRIOR + n) / (3 * PRIOR + n.sum(-1, keepdims=True))
    return p @ V - V[:, None]
