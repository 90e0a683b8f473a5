"""Value-function bounds for point-based POMDP solvers.

- :func:`blind_lower_bound`: one alpha vector per action, the value of repeating that action
  forever (Hauskrecht 2000); iterated from a constant bound, so every iterate is valid.
- :func:`fast_informed_bound`: the fast informed bound (FIB) ``Q(s, a)``, tighter than QMDP;
  iterated downwards from a constant upper bound, so every iterate is an upper bound.
- :class:`AlphaSet`: a growable set of alpha vectors (the lower bound).
- :class:`SawtoothSet`: belief/value points over corner values with sawtooth interpolation
  (the upper bound), evaluated for many beliefs at once and incrementally.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from apomdp.solvers.compiled import CompiledPOMDP

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def blind_lower_bound(
    model: CompiledPOMDP, tolerance: float = 1e-9, max_iterations: int = 5000
) -> FloatArray:
    """``alpha_a = R[:, a] + gamma T[a] alpha_a`` for every action, shape ``(A, S)``."""
    g = model.discount
    r = model.R.T  # (A, S)
    alpha = np.full_like(r, float(r.min()) / (1.0 - g))
    scale = max(1.0, float(np.abs(r).max()) / (1.0 - g))
    for _ in range(max_iterations):
        new = r + g * model.back_project_all(alpha[:, :, None])[:, :, 0]
        done = float(np.abs(new - alpha).max()) <= tolerance * scale
        alpha = new
        if done:
            break
    return np.asarray(alpha, dtype=np.float64)


def fast_informed_bound(
    model: CompiledPOMDP,
    tolerance: float = 1e-7,
    max_iterations: int = 2000,
    time_limit: float | None = None,
) -> FloatArray:
    """Fast informed bound ``Q[s, a]`` (an upper bound on the POMDP's optimal ``Q``).

    ``Q(s,a) = R(s,a) + gamma sum_o max_a' sum_s' T(s'|s,a) Z(o|s',a) Q(s',a')``, iterated from
    the constant ``max R / (1 - gamma)``; the iterates decrease monotonically and each one is a
    valid upper bound, so stopping early (``time_limit``) is safe.
    """
    g = model.discount
    n_a, n_s, n_o = model.n_actions, model.n_states, model.n_observations
    q = np.full((n_s, n_a), float(model.R.max()) / (1.0 - g))
    scale = max(1.0, float(np.abs(q).max()))
    t0 = time.perf_counter()
    for _ in range(max_iterations):
        # h[a, s', o, a'] = Z[a, s', o] Q[s', a']; back-projected through T[a].
        h = model.Z[:, :, :, None] * q[None, :, None, :]
        x = model.back_project_all(h.reshape(n_a, n_s, n_o * n_a)).reshape(n_a, n_s, n_o, n_a)
        new = model.R + g * x.max(axis=3).sum(axis=2).T
        new = np.minimum(new, q)  # keep the sequence monotone against rounding
        done = float(np.abs(new - q).max()) <= tolerance * scale
        q = new
        if done or (time_limit is not None and time.perf_counter() - t0 > time_limit):
            break
    return np.asarray(q, dtype=np.float64)


class AlphaSet:
    """A growable set of alpha vectors with their actions (the lower bound).

    Vectors are appended; :meth:`compact` removes some and returns the index map so that
    callers holding indices can remap them.
    """

    def __init__(self, alphas: FloatArray, actions: IntArray) -> None:
        self._a = np.array(alphas, dtype=np.float64)
        self._act = np.array(actions, dtype=np.int64)
        self._n = int(self._a.shape[0])

    @property
    def size(self) -> int:
        """Number of vectors."""
        return self._n

    @property
    def vectors(self) -> FloatArray:
        """``(K, S)`` view of the vectors."""
        return self._a[: self._n]

    @property
    def actions(self) -> IntArray:
        """``(K,)`` actions."""
        return self._act[: self._n]

    def add(self, alpha: FloatArray, action: int) -> int:
        """Append a vector; returns its index."""
        if self._n == self._a.shape[0]:
            cap = max(16, 2 * self._n)
            grown = np.empty((cap, self._a.shape[1]))
            grown[: self._n] = self._a[: self._n]
            acts = np.empty(cap, dtype=np.int64)
            acts[: self._n] = self._act[: self._n]
            self._a, self._act = grown, acts
        self._a[self._n] = alpha
        self._act[self._n] = action
        self._n += 1
        return self._n - 1

    def values(self, beliefs: FloatArray, start: int = 0) -> FloatArray:
        """``(M, K - start)`` values of vectors ``start..`` at ``beliefs`` ``(M, S)``."""
        return np.asarray(beliefs @ self._a[start : self._n].T, dtype=np.float64)

    def value(self, belief: FloatArray) -> float:
        """``max_k alpha_k . b``."""
        return float((self.vectors @ belief).max())

    def compact(self, keep: NDArray[np.bool_]) -> IntArray:
        """Keep the marked vectors (order preserved); returns old index -> new index (or -1)."""
        idx = np.flatnonzero(keep)
        mapping = np.full(self._n, -1, dtype=np.int64)
        mapping[idx] = np.arange(idx.size)
        self._a = self._a[idx].copy()
        self._act = self._act[idx].copy()
        self._n = int(idx.size)
        return mapping


class SawtoothSet:
    """Upper bound: corner values plus belief points, with sawtooth interpolation.

    ``U(b) = b.v + min(0, min_i phi_i(b) (V_i - b_i.v))`` with ``phi_i(b) = min_{s in
    supp(b_i)} b(s) / b_i(s)`` (Hauskrecht 2000). Points are only appended, so the minimum over
    the points added since some version can be folded into a cached value.
    """

    def __init__(self, corner: FloatArray) -> None:
        self.corner = np.array(corner, dtype=np.float64)
        self._idx = np.zeros(1024, dtype=np.int64)
        self._val = np.zeros(1024)
        self._starts: list[int] = []
        self._delta: list[float] = []
        self._nnz = 0

    @property
    def size(self) -> int:
        """Number of points."""
        return len(self._starts)

    def add(self, belief: FloatArray, value: float) -> None:
        """Add the point ``(b, V)`` (only if it lies below the corner interpolation)."""
        d = float(value - belief @ self.corner)
        if d >= 0:
            return
        sup = np.flatnonzero(belief)
        need = self._nnz + sup.size
        if need > self._idx.size:
            cap = max(2 * self._idx.size, need)
            self._idx = np.resize(self._idx, cap)
            self._val = np.resize(self._val, cap)
        self._idx[self._nnz : need] = sup
        self._val[self._nnz : need] = belief[sup]
        self._starts.append(self._nnz)
        self._delta.append(d)
        self._nnz = need

    def corner_values(self, beliefs: FloatArray) -> FloatArray:
        """``b . v`` for ``(M, S)`` beliefs."""
        return np.asarray(beliefs @ self.corner, dtype=np.float64)

    def correction(self, beliefs: FloatArray, start: int = 0) -> FloatArray:
        """``min(0, min_{i >= start} phi_i(b) d_i)`` for ``(M, S)`` beliefs."""
        m = beliefs.shape[0]
        if start >= self.size or m == 0:
            return np.zeros(m)
        lo = self._starts[start]
        starts = np.asarray(self._starts[start:], dtype=np.int64) - lo
        ratios = beliefs[:, self._idx[lo : self._nnz]] / self._val[lo : self._nnz]
        phi = np.minimum.reduceat(ratios, starts, axis=1)
        corr = phi * np.asarray(self._delta[start:])
        return np.asarray(np.minimum(corr.min(axis=1), 0.0), dtype=np.float64)

    def value(self, beliefs: FloatArray) -> FloatArray:
        """Upper bound at ``(M, S)`` beliefs."""
        return self.corner_values(beliefs) + self.correction(beliefs)
