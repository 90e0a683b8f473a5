"""What an operator can do to a live session (the console's buttons), as a mixin of
:class:`~apomdp.service.session.Session`.

Each action is committed to the store as an event (:mod:`apomdp.service.events`) before it
changes the live session, under the session's lock, so it is ordered with the steps and
survives a restart. Refusals are :class:`~apomdp.service.errors.Conflict` (HTTP 409) naming
the session's state, or :class:`~apomdp.errors.ValidationError` (422) for a bad argument;
neither records anything.

Undo removes the last step from the log (with the background plans installed after it) and
rebuilds the model by replaying the remaining log, exactly as a restart does: the counts, the
rewards, the policy and the next action are those of a session that never saw the step.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from apomdp.errors import ValidationError
from apomdp.service.errors import Conflict, NotFound
from apomdp.service.events import OperatorState, check_text
from apomdp.service.store import EventRow, Store, StoreError

if TYPE_CHECKING:
    from apomdp.scenarios import Scenario


class OperatorActions:
    """Annotate, pause, resume, override, undo, exclude, include and finish a session.

    The attributes below are the :class:`~apomdp.service.session.Session`'s own.
    """

    id: str
    steps: int
    scenario: Scenario
    operator: OperatorState
    closed: bool
    _lock: threading.Condition
    _store: Store
    _epoch: int

    if TYPE_CHECKING:  # provided by Session

        def _check_open(self) -> None: ...
        @property
        def complete(self) -> bool: ...
        def _fresh(self) -> None: ...
        def _replay(
            self,
            steps: Sequence[Any],
            plans: Sequence[Any],
            on_step: Any = None,
            kept: Any = None,
        ) -> None: ...
        def _last_step(self) -> tuple[tuple[int, ...], str] | None: ...

    def _record(self, kind: str, detail: dict[str, Any] | None = None) -> EventRow:
        """(lock held) Commit an event, then apply it."""
        event = EventRow(self.operator.next_seq, time.time(), self.steps, kind, detail or {})
        self._store.append_event(self.id, event)
        self.operator.apply(event)
        return event

    def events(self) -> list[EventRow]:
        """Every operator event of the session, in order."""
        with self._lock:
            self._check_open()
            return list(self.operator.events)

    def annotate(self, text: str) -> EventRow:
        """A timestamped note (1 to 2,000 characters), attached to the current step."""
        text = check_text(text, "text")
        with self._lock:
            self._check_open()
            return self._record("annotation", {"text": text})

    def pause(self) -> EventRow:
        """Refuse steps until :meth:`resume`; the pause is not counted as active time."""
        with self._lock:
            self._check_open()
            if self.operator.paused:
                raise Conflict("session", f"{self.id} is paused already")
            if self.complete:
                raise Conflict("session", f"{self.id} is complete")
            return self._record("pause")

    def resume(self) -> EventRow:
        """Accept steps again after :meth:`pause`."""
        with self._lock:
            self._check_open()
            if not self.operator.paused:
                raise Conflict("session", f"{self.id} is not paused")
            return self._record("resume")

    def set_override(self, action: int | str) -> EventRow:
        """Make the next step answer ``action`` (an index or a name) instead of the policy's
        action; it is learned as the action taken and marked as an override."""
        names = self.scenario.actions
        if isinstance(action, str):
            a = names.index(action)
        elif isinstance(action, int) and not isinstance(action, bool):
            a = int(action)
            names.name(a)  # in range
        else:
            raise ValidationError("action", "must be an action's name or index")
        with self._lock:
            self._check_open()
            if self.complete:
                raise Conflict("session", f"{self.id} is complete: it takes no more steps")
            return self._record("override", {"action": a, "action_name": names.name(a)})

    def cancel_override(self) -> EventRow:
        """Drop the pending override (the next step answers the policy's action)."""
        with self._lock:
            self._check_open()
            if self.operator.pending_override(self.steps) is None:
                raise Conflict("session", f"{self.id} has no pending override")
            return self._record("cancel_override")

    def undo(self) -> EventRow:
        """Remove the last step (a mistyped state): the model, the policy and the pending
        action become those before it, exactly."""
        with self._lock:
            self._check_open()
            last = self._last_step()
            if last is None:
                raise Conflict("session", f"{self.id} has no step to undo")
            state, action = last
            k = self.steps
            detail = {"step": k, "observation": list(state), "action_name": action}
            event = EventRow(self.operator.next_seq, time.time(), k, "undo", detail)
            self._store.undo_step(self.id, k, event)
            self.operator.apply(event)
            stored = self._store.load(self.id)
            if stored is None:  # deleted meanwhile by another process
                self.closed = True
                raise NotFound("session", f"no session {self.id!r}")
            self._epoch += 1  # a re-plan running now is not installed
            self._fresh()
            try:
                self._replay(stored.steps, stored.plans)
            except StoreError:
                self.closed = True  # unusable until a restart reports why
                raise
            return event

    def exclude(self, reason: str) -> EventRow:
        """Leave the session out of its study's analysis, for ``reason``."""
        reason = check_text(reason, "reason")
        with self._lock:
            self._check_open()
            return self._record("exclude", {"reason": reason})

    def include(self) -> EventRow:
        """Take an excluded session back into the analysis."""
        with self._lock:
            self._check_open()
            if self.operator.excluded is None:
                raise Conflict("session", f"{self.id} is not excluded")
            return self._record("include")

    def finish(self, reason: str | None = None) -> EventRow:
        """End the session now: it takes no more steps."""
        if reason is not None:
            reason = check_text(reason, "reason")
        with self._lock:
            self._check_open()
            if self.complete:
                raise Conflict("session", f"{self.id} is complete already")
            return self._record("finish", {"reason": reason or "ended by the operator"})
