"""What an operator does to a live session, and the state it leaves the session in.

Every operator action is an event stored with the session (:class:`~apomdp.service.store.
EventRow`: its order, wall time, the session's step count when it happened, its kind and
details):

==================  ===============================================================  ===========
kind                what it does                                                       details
==================  ===============================================================  ===========
``annotation``      a timestamped note ("participant laughed")                       ``text``
``pause``           the session refuses steps (409) until ``resume``                 —
``resume``          it accepts steps again; the pause does not count as active time  —
``override``        the next step answers this action instead of the policy's,       ``action``
                    and it is learned as the action taken
``cancel_override`` the pending override is dropped                                  —
``undo``            the last step is removed: the model rolls back exactly           ``step``
``exclude``         the session is left out of a study's analysis                    ``reason``
``include``         it is taken back in                                              —
``finish``          the session is complete now (no more steps)                      ``reason``
==================  ===============================================================  ===========

None of them changes what the model learns from the logged steps (an override's action *is* the
logged action; an undone step is gone from the log), so the operator state after a restart is a
fold of the events over the step count (:meth:`OperatorState.replay`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from apomdp.errors import ValidationError
from apomdp.service.store import EventRow
from apomdp.text import MAX_TEXT
from apomdp.text import check_text as checked_text

#: The event kinds, in the order of the table above.
KINDS = (
    "annotation", "pause", "resume", "override", "cancel_override", "undo", "exclude", "include",
    "finish",
)  # fmt: skip


def check_text(value: object, field_name: str) -> str:
    """Free text an operator typed: 1 to :data:`~apomdp.text.MAX_TEXT` characters (line
    breaks and tabs allowed), valid Unicode, no control character
    (:func:`apomdp.text.check_text`).

    Raises
    ------
    ValidationError
        Naming ``field_name``.
    """
    if not isinstance(value, str) or not value.strip():
        raise ValidationError(field_name, "must be non-empty text")
    return checked_text(value, field_name, MAX_TEXT, multiline=True)


@dataclass
class OperatorState:
    """A session's operator state (mutable; guarded by the session's lock).

    Attributes
    ----------
    paused_since
        Wall time of the pause in effect (``None``: not paused).
    paused_intervals
        The finished pauses, ``(start, end)`` wall times.
    override
        The action the next step answers (``None``: the policy's), set when the session had
        ``override_step`` steps.
    excluded
        Why the session is excluded from analysis (``None``: it is not).
    finished
        Why the operator ended the session (``None``: not ended by hand).
    events
        Every event, in order.
    """

    paused_since: float | None = None
    paused_intervals: list[tuple[float, float]] = field(default_factory=list)
    override: int | None = None
    override_step: int = 0
    excluded: str | None = None
    finished: str | None = None
    events: list[EventRow] = field(default_factory=list)

    @property
    def paused(self) -> bool:
        """Whether the session is paused."""
        return self.paused_since is not None

    @property
    def next_seq(self) -> int:
        """The number of the next event."""
        return self.events[-1].seq + 1 if self.events else 1

    def pending_override(self, steps: int) -> int | None:
        """The action the next step answers, if an override set at this step count is
        pending."""
        return self.override if self.override is not None and self.override_step == steps else None

    def paused_seconds(self, since: float, until: float) -> float:
        """Seconds of pause between wall times ``since`` and ``until``."""
        spans = list(self.paused_intervals)
        if self.paused_since is not None:
            spans.append((self.paused_since, until))
        return sum(max(0.0, min(b, until) - max(a, since)) for a, b in spans)

    def active_seconds(self, first: float | None, last: float | None) -> float:
        """Seconds from wall time ``first`` to ``last`` (a session's first and last steps),
        pauses excluded (0 without both)."""
        if first is None or last is None:
            return 0.0
        return max(0.0, last - first - self.paused_seconds(first, last))

    def apply(self, event: EventRow) -> None:
        """Take ``event`` into the state (it is recorded already)."""
        kind = event.kind
        if kind == "pause":
            self.paused_since = event.at
        elif kind == "resume" and self.paused_since is not None:
            self.paused_intervals.append((self.paused_since, event.at))
            self.paused_since = None
        elif kind == "override":
            self.override = int(event.detail["action"])
            self.override_step = event.step
        elif kind == "cancel_override":
            self.override = None
        elif kind == "exclude":
            self.excluded = str(event.detail["reason"])
        elif kind == "include":
            self.excluded = None
        elif kind == "finish":
            self.finished = str(event.detail.get("reason") or "ended by the operator")
        self.events.append(event)

    @classmethod
    def replay(cls, events: Sequence[EventRow]) -> OperatorState:
        """The state a session's stored events leave it in."""
        state = cls()
        for e in events:
            if e.kind not in KINDS:
                raise ValidationError("events", f"unknown event kind {e.kind!r}")
            state.apply(e)
        return state
