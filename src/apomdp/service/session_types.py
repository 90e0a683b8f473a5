"""The small values a live session's parts share: what a step decided, and the session's place
in a user study.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

from apomdp.service.store import StudyLink
from apomdp.service.views import Explanation
from apomdp.studies.length import SessionLength


@dataclass(frozen=True)
class StudyBinding:
    """A session's place in a user study, as the live session needs it.

    Attributes
    ----------
    link
        Study, participant, condition and position.
    length
        When the session is complete.
    gate
        Raises :class:`~apomdp.service.errors.Conflict` when the session may not step now (its
        study is closed, or an earlier session of the participant is not complete).
    """

    link: StudyLink
    length: SessionLength
    gate: Callable[[], None]


class Decision(NamedTuple):
    """What :meth:`Session._advance` decided for one step (a named tuple: made every step)."""

    action: int
    reward: float
    entropy: float
    due: bool
    explanation: Explanation
