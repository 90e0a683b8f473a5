"""How long a study session lasts (:class:`SessionLength`), apart from the study file's parser
so that the live session can import it alone."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SessionLength:
    """When a study session is complete.

    Attributes
    ----------
    steps
        After this many accepted steps (``None``: no step limit).
    minutes
        Or at the first step once this much active time has passed since the session's first
        step, pauses excluded (``None``: no time limit). At least one of the two is set.
    """

    steps: int | None = None
    minutes: float | None = None

    def reached(self, steps: int, active_seconds: float) -> bool:
        """Whether a session of ``steps`` steps and ``active_seconds`` of active time is
        complete."""
        if self.steps is not None and steps >= self.steps:
            return True
        return self.minutes is not None and active_seconds >= 60.0 * self.minutes

    def describe(self) -> str:
        """``"40 steps"``, ``"10 minutes"`` or ``"40 steps or 10 minutes"``."""
        parts = []
        if self.steps is not None:
            parts.append(f"{self.steps} steps")
        if self.minutes is not None:
            parts.append(f"{self.minutes:g} minutes")
        return " or ".join(parts)
