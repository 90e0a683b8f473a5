"""A session's step history in memory: what the dashboard draws over time.

Every accepted step appends one small record to :class:`StepHistory` (wall time, flat state,
action, reward, mean entropy, policy version and whether an operator chose the action: 45 bytes
in seven typed arrays, a few array
appends on the step path); :meth:`Session.replay <apomdp.service.session.Session.replay>` fills
it too, so a restarted server shows the whole history. Only the last :data:`HISTORY_LIMIT` steps
are kept (the step log in the store keeps them all). A reader copies the slice it asks for
under the session's lock (:meth:`StepHistory.since`) and builds its view outside it.
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass

#: Most steps a session's history keeps in memory (the oldest are dropped beyond it).
HISTORY_LIMIT = 100_000

#: Most steps one read returns by default (a reader asks again from the last for more: short
#: reads keep a long history's first load from holding up other requests), and at most.
HISTORY_PAGE = 1_000
HISTORY_PAGE_MAX = 50_000


@dataclass(frozen=True)
class HistorySlice:
    """Consecutive steps copied out of a :class:`StepHistory` (columns of equal length).

    Attributes
    ----------
    first
        The step number of the first row (1-based).
    at, state, action, reward, entropy, version, override
        Per step: wall time, flat state, action index, reward ``R(s, a)``, mean entropy
        ``H(T)`` and policy version, all at acting time, and whether an operator chose the
        action (1) or the policy did (0).
    """

    first: int
    at: array[float]
    state: array[int]
    action: array[int]
    reward: array[float]
    entropy: array[float]
    version: array[int]
    override: array[int]

    def __len__(self) -> int:
        return len(self.state)


class StepHistory:
    """The last ``limit`` steps of one session, in step order.

    Not thread-safe: the owning session's lock guards it.

    Parameters
    ----------
    limit
        Most steps kept (default :data:`HISTORY_LIMIT`); once twice as many are held the
        oldest are dropped down to ``limit``, so an append stays amortised O(1).
    """

    def __init__(self, limit: int = HISTORY_LIMIT) -> None:
        if limit < 1:
            raise ValueError(f"limit must be >= 1, got {limit}")
        self.limit = int(limit)
        self._first = 1
        self._at: array[float] = array("d")
        self._state: array[int] = array("q")
        self._action: array[int] = array("i")
        self._reward: array[float] = array("d")
        self._entropy: array[float] = array("d")
        self._version: array[int] = array("q")
        self._override: array[int] = array("b")

    @property
    def first(self) -> int:
        """The oldest step held (``last + 1`` while none is)."""
        return self._first

    @property
    def last(self) -> int:
        """The newest step held (0 before the first)."""
        return self._first + len(self._state) - 1

    def __len__(self) -> int:
        return len(self._state)

    @property
    def last_entropy(self) -> float | None:
        """The mean entropy at the newest step held (``None`` while none is)."""
        return self._entropy[-1] if self._entropy else None

    def append(
        self,
        at: float,
        state: int,
        action: int,
        reward: float,
        entropy: float,
        version: int,
        override: bool = False,
    ) -> None:
        """Record the next step (number :attr:`last` + 1)."""
        self._at.append(at)
        self._state.append(state)
        self._action.append(action)
        self._reward.append(reward)
        self._entropy.append(entropy)
        self._version.append(version)
        self._override.append(int(override))
        if len(self._state) >= 2 * self.limit:
            drop = len(self._state) - self.limit
            for column in self._columns():
                del column[:drop]
            self._first += drop

    def _columns(self) -> tuple[array[float] | array[int], ...]:
        return (
            self._at, self._state, self._action, self._reward, self._entropy, self._version,
            self._override,
        )  # fmt: skip

    def since(self, step: int, limit: int) -> HistorySlice:
        """Copies of the steps after ``step`` (the oldest held if it was dropped), at most
        ``limit`` of them."""
        lo = max(step + 1, self._first) - self._first
        hi = lo + max(limit, 0)
        return HistorySlice(
            self._first + lo,
            self._at[lo:hi],
            self._state[lo:hi],
            self._action[lo:hi],
            self._reward[lo:hi],
            self._entropy[lo:hi],
            self._version[lo:hi],
            self._override[lo:hi],
        )
