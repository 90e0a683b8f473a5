"""SARSOP's bounds on the optimal value ``V*``: how they start and how they are read.

Initial lower bound
    The blind policies' values (always take ``a``): ``alpha_a = R[:, a] + gamma T_a alpha_a``,
    solved for exactly on small models, iterated upwards from ``min R / (1 - gamma)`` on
    larger ones (every iterate is a valid lower bound). When the state is observed exactly,
    the MDP's ``Q[:, a]`` are exact vectors instead.
Initial upper bound
    The fast informed bound (Hauskrecht 2000):
    ``Q(s, a) = R(s, a) + gamma sum_o max_a' sum_s' T(s, a, s') Z(a, s', o) Q(s', a')``,
    iterated downwards from an upper bound (``max R / (1 - gamma)``, or the MDP's exact ``Q``
    for small models), so each iterate is valid and it may be cut short by a deadline. Its
    ``max_a Q(s, a)`` are the upper bound's corner values.
Reading the lower bound
    ``V(b) >= max_k b . G[k]`` (:func:`lower_value`, :func:`best_vector`).
Reading the upper bound
    Sawtooth interpolation (Hauskrecht 2000) over the corners and the points ``(b_i, V_i)``:
    ``V(b) <= b . corner + min_i phi_i(b) (V_i - b_i . corner)`` with
    ``phi_i(b) = min_{s in supp b_i} b(s) / b_i(s)`` (:func:`sawtooth_children`).

Array layouts are those of :mod:`apomdp.solvers.sarsop.state`.
"""

from __future__ import annotations

import time

import numba as nb
import numpy as np

from apomdp.solvers.sarsop.state import EPS, FloatArray, IntArray, Model

#: Up to this many states the MDP is solved exactly (policy iteration) for the bounds.
EXACT_MDP_MAX_STATES = 256


# ------------------------------------------------------------------------ kernels
@nb.njit(cache=True, inline="always")
def argmax(x):  # pragma: no cover
    """Index of the first maximum of ``x``."""
    best = 0
    for i in range(1, x.shape[0]):
        if x[i] > x[best]:
            best = i
    return best


@nb.njit(cache=True, inline="always")
def amax(x):  # pragma: no cover
    """``x.max()`` of a non-empty 1-D array (the first NaN if any, as numpy's), without the
    error path for an empty one that numba's ``max`` compiles."""
    m = x[0]
    if np.isnan(m):
        return m
    for i in range(1, x.shape[0]):
        v = x[i]
        if np.isnan(v):
            return v
        if v > m:
            m = v
    return m


@nb.njit(cache=True)
def blind(alpha, new, r_t, model, tol, max_iter):  # pragma: no cover
    """Iterate the blind policies' values ``alpha[a, s]`` upwards, in place (see
    :func:`blind_policy_vectors`), until no entry moves by more than ``tol``."""
    t_ptr, t_idx, t_val = model.t_ptr, model.t_idx, model.t_val
    gamma, n_s, n_a = model.gamma, model.n_s, model.n_a
    for _ in range(max_iter):
        diff = 0.0
        for a in range(n_a):
            for s in range(n_s):
                row = a * n_s + s
                acc = 0.0
                for k in range(t_ptr[row], t_ptr[row + 1]):
                    acc += t_val[k] * alpha[a, t_idx[k]]
                v = r_t[a, s] + gamma * acc
                new[a, s] = v
                d = abs(v - alpha[a, s])
                if d > diff:
                    diff = d
        for a in range(n_a):
            for s in range(n_s):
                alpha[a, s] = new[a, s]
        if diff <= tol:
            break


@nb.njit(cache=True)
def fib_step(q, model, out, acc):  # pragma: no cover
    """One application of the fast-informed-bound operator to ``q[s, a]`` (into ``out``).

    ``acc`` is an ``(O, A)`` work buffer.
    """
    r, z, t_ptr, t_idx, t_val = model.r, model.z, model.t_ptr, model.t_idx, model.t_val
    gamma, n_s, n_a, n_o = model.gamma, model.n_s, model.n_a, model.n_o
    for a in range(n_a):
        for s in range(n_s):
            row = a * n_s + s
            for o in range(n_o):
                for a2 in range(n_a):
                    acc[o, a2] = 0.0
            for k in range(t_ptr[row], t_ptr[row + 1]):
                sp = t_idx[k]
                p = t_val[k]
                for o in range(n_o):
                    po = p * z[a, sp, o]
                    if po != 0.0:
                        for a2 in range(n_a):
                            acc[o, a2] += po * q[sp, a2]
            tot = 0.0
            for o in range(n_o):
                m = acc[o, 0]
                for a2 in range(1, n_a):
                    if acc[o, a2] > m:
                        m = acc[o, a2]
                tot += m
            out[s, a] = r[s, a] + gamma * tot


@nb.njit(cache=True)
def fib(q, new, acc, model, tol, max_iter):  # pragma: no cover
    """Iterate the FIB operator downwards from an upper bound ``q``, in place (each iterate
    valid), until no entry moves by more than ``tol``."""
    n_s, n_a = model.n_s, model.n_a
    for _ in range(max_iter):
        fib_step(q, model, new, acc)
        diff = 0.0
        for s in range(n_s):
            for a in range(n_a):
                v = new[s, a]
                if v > q[s, a]:
                    v = q[s, a]
                d = q[s, a] - v
                if d > diff:
                    diff = d
                q[s, a] = v
        if diff <= tol:
            break


@nb.njit(cache=True, inline="always")
def lower_value(b, G, k_end):  # pragma: no cover
    """The lower bound ``max_k b . G[k]`` at belief ``b`` over the vectors ``G[:k_end]``."""
    best_v = -np.inf
    for k in range(k_end):
        v = 0.0
        for s in range(b.shape[0]):
            if b[s] != 0.0:
                v += b[s] * G[k, s]
        if v > best_v:
            best_v = v
    return best_v


@nb.njit(cache=True, inline="always")
def best_vector(b, G, k_end):  # pragma: no cover
    """The first of the vectors ``G[:k_end]`` best at belief ``b``."""
    best_v = -np.inf
    best_k = 0
    for k in range(k_end):
        v = 0.0
        for s in range(b.shape[0]):
            if b[s] != 0.0:
                v += b[s] * G[k, s]
        if v > best_v:
            best_v = v
            best_k = k
    return best_k


@nb.njit(cache=True, inline="always")
def sawtooth_children(n, first, stop, model, upper, caches, scratch):  # pragma: no cover
    """Tighten the cached upper bounds ``cub[n, a, o]`` of node ``n``'s possible children.

    Child ``b = joint[a, o] / poba[n, a, o]`` (``scratch`` holds node ``n``'s successors) is
    bounded by the corners and the points ``first..stop-1`` (the others are folded into
    ``cub`` already). A point needing a state ``b`` lacks (``phi = 0``, found from the 64-bit
    support signatures) or retired (``p_delta == 0``) is skipped.
    """
    # (one loop over all children, the arrays unpacked once: a helper per child would
    # reference-count its array arguments in the loop, and spill the point loop's registers)
    corner, p_ptr, p_idx, p_val = upper.corner, upper.p_ptr, upper.p_idx, upper.p_val
    p_delta, p_sig = upper.p_delta, upper.p_sig
    poba, cub = caches.poba, caches.cub
    joint, sup, nsup = scratch.joint, scratch.sup, scratch.nsup
    for a in range(model.n_a):
        ns = nsup[a]
        for o in range(model.n_o):
            po = poba[n, a, o]
            if po <= EPS:
                continue
            inv = 1.0 / po
            if not (first < stop or cub[n, a, o] == np.inf):
                continue
            cv = 0.0
            csig = np.int64(0)
            for j in range(ns):
                sp = sup[a, j]
                v = joint[a, o, sp]
                if v > 0.0:
                    cv += v * corner[sp]
                    csig |= np.int64(1) << (sp & 63)
            cv *= inv
            ub = cub[n, a, o]
            if ub > cv:
                ub = cv
            for i in range(first, stop):
                if p_sig[i] & ~csig or p_delta[i] == 0.0:
                    continue  # a state of point i is impossible here (phi = 0), or retired
                phi = np.inf
                for e in range(p_ptr[i], p_ptr[i + 1]):
                    ratio = joint[a, o, p_idx[e]] * inv / p_val[e]
                    if ratio < phi:
                        phi = ratio
                        if phi == 0.0:
                            break
                cand = cv + phi * p_delta[i]
                if cand < ub:
                    ub = cand
            cub[n, a, o] = ub


# ----------------------------------------------------------------- initial bounds
def blind_policy_vectors(model: Model) -> FloatArray:
    """Blind-policy lower bound vectors ``(A, S)``.

    Up to :data:`EXACT_MDP_MAX_STATES` states each policy's value is solved for exactly,
    ``(I - gamma T_a) alpha_a = R_a`` (LAPACK, plain numpy), and certified by one more step
    (:func:`certified_below`); larger models iterate upwards from ``min R / (1 - gamma)``
    (compiled: :func:`blind`; every iterate is a valid bound). Iterating converges at the
    rate ``gamma``: on aloha (``gamma = 0.999``) its 5000 iterations stop about 3 below the
    exact values, which the trials then have to make up.
    """
    if model.n_s <= EXACT_MDP_MAX_STATES:
        return _blind_exactly(model)
    return _blind_iterated(model)


def _blind_exactly(model: Model) -> FloatArray:
    """The blind policies' exact values ``(A, S)``, certified (see :func:`blind_policy_vectors`)."""
    gamma, n_s, n_a = model.gamma, model.n_s, model.n_a
    csr = _padded_csr(model)
    states = np.arange(n_s)
    alpha = np.empty((n_a, n_s))
    for a in range(n_a):
        rows = a * n_s + states
        v = _policy_value(csr, rows, np.ascontiguousarray(model.r[:, a]), gamma)
        step = _expected(csr, v)[rows]
        alpha[a] = certified_below(v, model.r[:, a] + gamma * step, gamma)
    return alpha


def _blind_iterated(model: Model) -> FloatArray:
    """The blind policies' values iterated upwards (see :func:`blind_policy_vectors`)."""
    r_t = np.ascontiguousarray(model.r.T)
    gamma = model.gamma
    alpha = np.full((model.n_a, model.n_s), float(r_t.min()) / (1.0 - gamma))
    scale = max(1.0, float(np.abs(r_t).max()) / (1.0 - gamma))
    blind(alpha, np.empty_like(alpha), r_t, model, 1e-9 * scale, 5000)
    return alpha


def certified_below(v: FloatArray, bv: FloatArray, gamma: float) -> FloatArray:
    """A certified lower bound on the fixed point of a monotone ``gamma``-contraction ``B``
    (a fixed policy's or controller's backup), from ``v`` and ``bv = B v``.

    With ``delta = max(v - B v, 0)``, ``w = v - delta / (1 - gamma)`` has ``B w = B v - gamma
    delta / (1 - gamma) >= w``, so the fixed point is at least ``B w``, which is returned. (An
    exact ``v`` up to rounding is shifted by a rounding-sized amount.)
    """
    delta = max(float(np.max(v - bv)), 0.0)
    return np.asarray(bv - gamma * delta / (1.0 - gamma), dtype=np.float64)


def _padded_csr(model: Model) -> tuple[IntArray, IntArray, FloatArray]:
    """The CSR rows of ``T`` as ``(lengths, idx, val)``, ``idx[row, j]``/``val[row, j]`` the
    ``j``-th entry of ``row`` (zeros past its length)."""
    t_ptr = model.t_ptr
    lengths = np.diff(t_ptr)
    width = max(1, int(lengths.max(initial=0)))
    rows = np.repeat(np.arange(lengths.shape[0]), lengths)
    pos = np.arange(t_ptr[-1]) - t_ptr[rows]
    idx = np.zeros((lengths.shape[0], width), dtype=np.int64)
    val = np.zeros((lengths.shape[0], width))
    idx[rows, pos] = model.t_idx
    val[rows, pos] = model.t_val
    return lengths, idx, val


def _policy_value(
    csr: tuple[IntArray, IntArray, FloatArray], rows: IntArray, reward: FloatArray, gamma: float
) -> FloatArray:
    """``v = (I - gamma T_pi)^-1 r`` for the policy whose rows of ``T`` (in the padded CSR of
    :func:`_padded_csr`) are ``rows`` (one per state), by LAPACK's ``dgesv``."""
    from scipy.linalg._flapack import dgesv  # scipy.linalg.lapack's (see apomdp.cli.blas)

    lengths, idx, val = csr
    n_s = rows.shape[0]
    states = np.arange(n_s)
    m = np.eye(n_s)
    for j in range(int(lengths[rows].max(initial=0))):
        on = lengths[rows] > j
        m[states[on], idx[rows[on], j]] -= gamma * val[rows[on], j]
    _, _, v, info = dgesv(m, reward)
    if info != 0:
        raise np.linalg.LinAlgError("Matrix is singular to machine precision.")
    return np.asarray(v, dtype=np.float64)


def _expected(csr: tuple[IntArray, IntArray, FloatArray], v: FloatArray) -> FloatArray:
    """``sum_s' T(s, a, s') v(s')`` for every row ``a * S + s``, over each row's entries in
    order."""
    _, idx, val = csr
    acc = np.zeros(idx.shape[0])
    for j in range(idx.shape[1]):
        acc += val[:, j] * v[idx[:, j]]
    return acc


def _mdp_q(model: Model, max_iter: int) -> FloatArray:
    """Exact ``Q[s, a]`` of the underlying MDP by policy iteration (dense evaluation).

    Plain numpy, once per solve: milliseconds up to :data:`EXACT_MDP_MAX_STATES` states (9 ms
    on Hallway2's 92, 0.7 ms compiled), where compiling ``np.linalg.solve`` took 3.6 s on a
    cold cache. The numbers are a compiled loop's, bit for bit: each policy is evaluated with
    LAPACK's ``dgesv`` (scipy's, the routine numba's ``np.linalg.solve`` calls) and each row's
    successor sum runs over the row's entries in order.
    """
    r, gamma, n_s, n_a = model.r, model.gamma, model.n_s, model.n_a
    csr = _padded_csr(model)
    states = np.arange(n_s)
    pi = np.argmax(r, axis=1)  # the first best immediate reward
    q = np.zeros((n_s, n_a))
    for _ in range(max_iter):
        v = _policy_value(csr, pi * n_s + states, r[states, pi], gamma)
        q = np.ascontiguousarray(r + gamma * _expected(csr, v).reshape(n_a, n_s).T)
        cur = q[states, pi]
        tol = 1e-10 * (1.0 + np.abs(cur))
        best = pi.copy()
        for a in range(n_a):
            best[q[:, a] > q[states, best] + tol] = a
        if np.array_equal(best, pi):
            break
        pi = best
    return q


def exact_mdp_q(model: Model) -> FloatArray | None:
    """Exact ``Q`` of the underlying MDP for small models (``None`` above the size limit)."""
    if model.n_s > EXACT_MDP_MAX_STATES:
        return None
    return _mdp_q(model, 1000)


def fast_informed_bound(model: Model, start: FloatArray, deadline: float | None) -> FloatArray:
    """Iterate the FIB operator down from the upper bound ``start`` until converged or late."""
    q = start
    acc = np.empty((model.n_o, model.n_a))
    for _ in range(200):
        new = np.array(q, dtype=np.float64, order="C")
        fib(new, np.empty_like(new), acc, model, 1e-9 * max(1.0, float(np.abs(new).max())), 25)
        done = float(np.abs(new - q).max()) <= 1e-9 * max(1.0, float(np.abs(q).max()))
        q = new
        if done or (deadline is not None and time.perf_counter() > deadline):
            break
    return np.asarray(q, dtype=np.float64)


def initial_upper_bound(
    model: Model,
    previous_fib: FloatArray | None,
    deadline: float | None,
    q_mdp: FloatArray | None = None,
) -> FloatArray:
    """The fast informed bound ``Q[s, a]``, started from the best valid upper bound at hand.

    Parameters
    ----------
    model
        The model.
    previous_fib
        A previous solve's bound on a nearby model (used if ``q_mdp`` is not given).
    deadline
        ``time.perf_counter()`` value after which iterating stops (``None``: none).
    q_mdp
        The MDP's exact ``Q``, if computed.
    """
    g = model.gamma
    if q_mdp is not None:
        # the MDP's Q is an upper bound and the FIB operator maps it below itself
        start = q_mdp
    elif previous_fib is not None and previous_fib.shape == (model.n_s, model.n_a):
        # Make the previous model's bound valid for this one: if H(q) <= q + r, then
        # q + r / (1 - gamma) is a fixed point bound (H shifts constants by gamma).
        q = previous_fib
        hq = np.empty_like(q)
        fib_step(q, model, hq, np.empty((model.n_o, model.n_a)))
        excess = max(0.0, float((hq - q).max()))
        start = q + excess / (1.0 - g)
    else:
        start = np.full((model.n_s, model.n_a), float(model.r.max()) / (1.0 - g))
    return fast_informed_bound(model, start, deadline)
