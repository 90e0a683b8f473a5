"""Validation of transition samples ``(trial, s, a, s', weight)`` before a learner records them.

Both learners (flat counts and factored counts) accept the same sample forms; this is the one
place where they are broadcast, range-checked and stripped of zero weights, so a bad sample is
refused before anything is recorded.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def check_samples(
    state: ArrayLike,
    action: ArrayLike,
    next_state: ArrayLike,
    weight: ArrayLike,
    trial: ArrayLike | None,
    n_learners: int,
    batched: bool,
    n_states: int,
    n_actions: int,
) -> tuple[IntArray, IntArray, IntArray, IntArray, FloatArray]:
    """Samples ``(trial, s, a, s', weight)`` broadcast, range-checked, zero weights dropped.

    ``trial`` ``None`` means one sample per learner of a batch (or learner 0). Raises
    :class:`ValidationError` naming the first bad field, before anything is recorded.
    """
    s = np.atleast_1d(np.asarray(state, dtype=np.int64))
    a = np.atleast_1d(np.asarray(action, dtype=np.int64))
    s2 = np.atleast_1d(np.asarray(next_state, dtype=np.int64))
    if trial is None:
        b = np.arange(n_learners, dtype=np.int64) if batched else np.zeros_like(s)
    else:
        b = np.atleast_1d(np.asarray(trial, dtype=np.int64))
    try:
        b, s, a, s2 = np.broadcast_arrays(b, s, a, s2)
    except ValueError:
        raise ValidationError("record", "state, action and next_state lengths differ") from None
    w = np.broadcast_to(np.asarray(weight, dtype=np.float64), s.shape)
    for name, arr, hi in (
        ("trial", b, n_learners),
        ("state", s, n_states),
        ("action", a, n_actions),
        ("next_state", s2, n_states),
    ):
        if arr.size and (arr.min() < 0 or arr.max() >= hi):
            raise ValidationError(name, f"must be in 0..{hi - 1}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValidationError("weight", "must be finite and >= 0")
    keep = w > 0
    return b[keep], s[keep], a[keep], s2[keep], np.asarray(w[keep], dtype=np.float64)
