"""Learners for users whose dynamics change: exponential forgetting and a sliding window.

Both are :class:`~apomdp.learning.counts.TransitionCounts` whose samples fade: forgetting multiplies
counts by ``lambda`` (per sampled pair or for every pair of the learner, see
:class:`ForgettingMode`), a window removes the samples of the step that left it. The prior
pseudo-count never fades.
"""

from __future__ import annotations

from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError
from apomdp.learning.counts import DEFAULT_PRIOR, TransitionCounts

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class ForgettingMode(StrEnum):
    """Where forgetting applies.

    ``PAIR`` decays a row ``(s, a)`` when it receives a sample; ``GLOBAL`` decays every row of a
    learner at each of its samples (rows not visited for a long time become uncertain again).
    """

    PAIR = "pair"
    GLOBAL = "global"

    @classmethod
    def parse(cls, value: ForgettingMode | str, field: str = "forgetting_mode") -> ForgettingMode:
        """The mode named ``value`` (or a :class:`~apomdp.errors.ValidationError` naming
        ``field``)."""
        try:
            return cls(value)
        except ValueError:
            allowed = ", ".join(m.value for m in cls)
            raise ValidationError(field, f"must be one of {allowed}, got {value!r}") from None


class DecayingCounts(TransitionCounts):
    """Transition counts with exponential forgetting (for users whose dynamics change).

    Before a learner integrates the samples of one :meth:`record` call, its counts are
    multiplied by ``decay``: with ``mode="pair"`` only the rows ``(s, a)`` being updated
    decay (a row's old outcomes fade as it is revisited), with ``mode="global"`` every row of
    that learner decays (rows not visited for a long time become uncertain again, so count
    bonuses re-explore them). The prior pseudo-count never decays.

    Parameters
    ----------
    n_states, n_actions, prior, batch
        As :class:`~apomdp.learning.counts.TransitionCounts`.
    decay
        ``lambda`` in ``(0, 1]``; ``1`` is exactly no forgetting (the decay step is skipped).
    mode
        :class:`ForgettingMode` (or its value ``"pair"`` / ``"global"``).
    """

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        decay: float,
        mode: ForgettingMode | str = ForgettingMode.PAIR,
        prior: float = DEFAULT_PRIOR,
        batch: int | None = None,
    ) -> None:
        if not (np.isfinite(decay) and 0.0 < decay <= 1.0):
            raise ValidationError("forgetting", f"must be in (0, 1], got {decay!r}")
        self.mode = ForgettingMode.parse(mode)
        super().__init__(n_states, n_actions, prior, batch)
        self.decay = float(decay)

    def _before_record(self, b: IntArray, s: IntArray, a: IntArray) -> None:
        if self.decay == 1.0:
            return
        if self.mode is ForgettingMode.PAIR:
            self._rescale(b, (b * self._S + s) * self._A + a, self.decay)
        else:
            self._rescale(np.unique(b), None, self.decay)


class WindowedCounts(TransitionCounts):
    """Transition counts over a sliding window: only the last ``window`` steps of a learner.

    A step is one :meth:`record` call that includes samples of the learner; when a learner
    integrates its step ``t``, the samples of its step ``t - window`` are removed again.

    Parameters
    ----------
    n_states, n_actions, prior, batch
        As :class:`~apomdp.learning.counts.TransitionCounts`.
    window
        ``W >= 1`` steps kept.
    """

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        window: int,
        prior: float = DEFAULT_PRIOR,
        batch: int | None = None,
    ) -> None:
        if isinstance(window, bool) or not isinstance(window, int | np.integer) or window < 1:
            raise ValidationError("window", f"must be an integer >= 1, got {window!r}")
        super().__init__(n_states, n_actions, prior, batch)
        self.window = int(window)
        self._step = np.zeros(self._B, dtype=np.int64)
        self._hist: tuple[IntArray, IntArray, IntArray, IntArray, FloatArray, IntArray] = (
            *(np.zeros(0, dtype=np.int64) for _ in range(4)),
            np.zeros(0),
            np.zeros(0, dtype=np.int64),
        )  # type: ignore[assignment]

    def _before_record(self, b: IntArray, s: IntArray, a: IntArray) -> None:
        self._step[np.unique(b)] += 1
        hb, hs, ha, hs2, hw, hstep = self._hist
        expired = hstep <= self._step[hb] - self.window
        if np.any(expired):
            self._apply(hb[expired], hs[expired], ha[expired], hs2[expired], -hw[expired])
            keep = ~expired
            self._hist = (hb[keep], hs[keep], ha[keep], hs2[keep], hw[keep], hstep[keep])

    def _after_record(
        self, b: IntArray, s: IntArray, a: IntArray, s2: IntArray, w: FloatArray
    ) -> None:
        hb, hs, ha, hs2, hw, hstep = self._hist
        self._hist = (
            np.concatenate((hb, b)),
            np.concatenate((hs, s)),
            np.concatenate((ha, a)),
            np.concatenate((hs2, s2)),
            np.concatenate((hw, np.asarray(w, dtype=np.float64))),
            np.concatenate((hstep, self._step[b])),
        )

    def _copy_extra(self, new: TransitionCounts) -> None:
        assert isinstance(new, WindowedCounts)
        new._step = self._step.copy()
        new._hist = self._hist  # arrays are replaced, never modified in place
