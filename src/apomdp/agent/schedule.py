"""When the αPOMDP loop re-solves its POMDP (the paper's policy calculation period ``t_c``).

The original code used ``t_c = 0`` for "never" and the sentinel ``-1`` for a growing period
``ceil(i / 10)``; here each is a named schedule object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from apomdp.errors import ValidationError


class ReplanSchedule(Protocol):
    """Decides, after the ``step``-th integrated sample (1-based), whether to re-plan."""

    def due(self, step: int) -> bool:
        """True if the policy is re-computed after sample number ``step``."""
        ...

    def describe(self) -> str:
        """Short label, e.g. ``"every 20"``."""
        ...


@dataclass(frozen=True)
class Never:
    """Keep the initial policy for the whole run (``t_c = 0``)."""

    def due(self, step: int) -> bool:
        """Never."""
        return False

    def describe(self) -> str:
        """``"never"``."""
        return "never"


@dataclass(frozen=True)
class Every:
    """Re-plan after every ``period``-th sample (``t_c = period``; the paper used 1 and 20)."""

    period: int = 1

    def __post_init__(self) -> None:
        if isinstance(self.period, bool) or not isinstance(self.period, int) or self.period < 1:
            raise ValidationError("replan_every", f"must be an integer >= 1, got {self.period!r}")

    def due(self, step: int) -> bool:
        """``step % period == 0``."""
        return step % self.period == 0

    def describe(self) -> str:
        """``"every N"``."""
        return f"every {self.period}"


@dataclass(frozen=True)
class Growing:
    """The original's "dynamic" period: after sample ``i``, re-plan if ``i % ceil(i/k) == 0``.

    Parameters
    ----------
    divisor
        ``k`` (the original used 10): re-plans are frequent early and thin out later.
    """

    divisor: int = 10

    def __post_init__(self) -> None:
        if self.divisor < 1:
            raise ValidationError("divisor", f"must be >= 1, got {self.divisor}")

    def due(self, step: int) -> bool:
        """``step % ceil(step / divisor) == 0``."""
        return step % math.ceil(step / self.divisor) == 0

    def describe(self) -> str:
        """``"growing (ceil(i/k))"``."""
        return f"growing ceil(i/{self.divisor})"


def from_period(t_c: int) -> ReplanSchedule:
    """Map the paper's integer ``t_c`` to a schedule: ``0`` never, ``n >= 1`` every ``n``."""
    if isinstance(t_c, bool) or not isinstance(t_c, int) or t_c < 0:
        raise ValidationError("replan_every", f"must be an integer >= 0, got {t_c!r}")
    return Never() if t_c == 0 else Every(t_c)
