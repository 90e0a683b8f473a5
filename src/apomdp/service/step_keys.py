"""Exactly-once steps: a step's request key, so that a retried step is answered, not learned.

A client that did not get a step's reply (a timeout, a dropped connection, a server stopped or
failed over) cannot know whether the step was learned. It sends every step with a key of its
choosing (HTTP ``Idempotency-Key``; the Python client sends a random one and retries with it);
the key is stored with the step, in the same row and commit. A step whose key the session
already holds is not learned again: the session answers it with the first reply, rebuilt from
the stored row (the action, the figures, the explanation and whether the session was complete
after it). The same key with another observation is refused.

A session remembers the keys of its last :data:`KEY_WINDOW` keyed steps (rebuilt from the store
when it is restored); a retry comes within seconds, not thousands of steps later.
"""

from __future__ import annotations

import re
from collections import OrderedDict

from apomdp.errors import ValidationError
from apomdp.service.store_rows import StepRow
from apomdp.service.views import Explanation, StepResult

#: Keyed steps a session remembers, the newest.
KEY_WINDOW = 10_000
#: Longest request key.
MAX_KEY_LENGTH = 255
#: The HTTP header (and the field named in errors).
KEY_HEADER = "Idempotency-Key"
_KEY = re.compile(rf"[\x21-\x7e]{{1,{MAX_KEY_LENGTH}}}")


def check_request_key(key: object) -> str:
    """``key`` checked: 1 to :data:`MAX_KEY_LENGTH` visible ASCII characters.

    Raises
    ------
    ValidationError
        Naming ``Idempotency-Key``.
    """
    if not isinstance(key, str) or not _KEY.fullmatch(key):
        shown = repr(key) if not isinstance(key, str) or len(key) <= 40 else repr(key[:40]) + "..."
        raise ValidationError(
            KEY_HEADER, f"must be 1 to {MAX_KEY_LENGTH} visible ASCII characters, got {shown}"
        )
    return key


class RequestKeys:
    """The request keys of a session's last :data:`KEY_WINDOW` keyed steps, with their steps."""

    def __init__(self, window: int = KEY_WINDOW) -> None:
        self.window = int(window)
        self._steps: OrderedDict[str, int] = OrderedDict()

    def step_of(self, key: str) -> int | None:
        """The step that carried ``key`` (``None``: none remembered)."""
        return self._steps.get(key)

    def remember(self, key: str, step: int) -> None:
        """Record that step ``step`` carried ``key`` (forgetting the oldest beyond the window)."""
        self._steps[key] = step
        if len(self._steps) > self.window:
            self._steps.popitem(last=False)

    def __len__(self) -> int:
        return len(self._steps)


def repeated_result(row: StepRow, state: int, key: str, actions: tuple[str, ...]) -> StepResult:
    """The first reply of the stored step ``row`` that carried ``key``, for a retry observing
    flat ``state``.

    Raises
    ------
    ValidationError
        Naming ``Idempotency-Key``, if the retry observed another state (another request under
        the same key), or the stored step has no figures to answer with.
    """
    if row.state != state:
        raise ValidationError(
            KEY_HEADER, f"{key!r} was used for step {row.step} with another observation"
        )
    d = row.detail
    if d is None:  # (keys came with schema 4, figures with schema 3: not reached)
        raise ValidationError(KEY_HEADER, f"{key!r}: step {row.step} has no stored reply")
    why = Explanation(d.top, d.suggested, d.override, d.impact, d.bonus, actions)
    return StepResult(
        row.action, actions[row.action], row.step, d.version, d.reward, d.entropy, row.complete,
        why,
    )  # fmt: skip
