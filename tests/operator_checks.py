"""Shared check: a transition operator agrees with its own dense tensor."""

import numpy as np


def check_operator_against_dense(op, rng):
    """expectation / entropy / policy_matrix / predict agree with the dense tensor."""
    t = op.dense()  # batch + (A, S, S)
    s, a = op.n_states, op.n_actions
    batch = op.batch_shape
    x = rng.normal(size=(*batch, s))
    np.testing.assert_allclose(
        op.expectation(x), np.swapaxes(t @ x[..., None, :, None], -2, -3)[..., 0], atol=1e-12
    )
    rows = np.swapaxes(t, -2, -3)  # batch + (S, A, S)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -np.where(rows > 0, rows * np.log2(np.where(rows > 0, rows, 1)), 0).sum(-1)
    np.testing.assert_allclose(op.entropy(), h, atol=1e-12)
    pi = rng.integers(0, a, size=(*batch, s))
    want = np.take_along_axis(rows, pi[..., None, None], axis=-2)[..., 0, :]
    np.testing.assert_allclose(op.policy_matrix(pi), want, atol=1e-12)
    bel = rng.dirichlet(np.ones(s), size=batch if batch else None)
    act = rng.integers(0, a, size=batch) if batch else np.asarray(int(rng.integers(0, a)))
    want_p = np.einsum(
        "...s,...st->...t",
        bel,
        np.take_along_axis(t, np.asarray(act).reshape(*batch, 1, 1, 1), axis=-3)[..., 0, :, :],
    )
    np.testing.assert_allclose(op.predict(bel, act), want_p, atol=1e-12)
