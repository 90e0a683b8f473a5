"""Why a solve stopped: the reasons every solver reports (``stopped`` in results and outputs)."""

from __future__ import annotations

from typing import Literal

from apomdp.errors import ValidationError

#: Why a solve stopped:
#:
#: - ``"converged"``: the solver's own criterion is met (the gap at the initial belief within
#:   the precision for SARSOP and PBVI; the Bellman residual within the tolerance, or a stable
#:   policy, for the MDP solvers under QMDP);
#: - ``"stalled"``: the bounds stopped improving (see the solver's ``stall_iterations``);
#: - ``"timeout"``: the time limit was reached;
#: - ``"max_iterations"``: the cap on iterations (trials, rounds, sweeps) was reached;
#: - ``"max_alpha_vectors"``: the lower bound holds ``max_alpha_vectors`` after pruning.
StopReason = Literal["converged", "stalled", "timeout", "max_iterations", "max_alpha_vectors"]

#: The values of :data:`StopReason`.
STOP_REASONS: tuple[StopReason, ...] = (
    "converged",
    "stalled",
    "timeout",
    "max_iterations",
    "max_alpha_vectors",
)


def check_stall_rule(iterations: int | None, tolerance: float) -> None:
    """Refuse a stall rule a solver cannot apply (``stall_iterations``, ``stall_tolerance``).

    Raises
    ------
    ValidationError
        If ``iterations`` is not ``None`` and below 1, or ``tolerance`` is outside ``[0, 1)``.
    """
    if iterations is not None and iterations < 1:
        raise ValidationError("stall_iterations", f"must be >= 1, got {iterations}")
    if not 0 <= tolerance < 1:
        raise ValidationError("stall_tolerance", f"must be in [0, 1), got {tolerance}")


def check_time_limit(seconds: float | None, name: str = "time_limit") -> None:
    """Refuse a time limit that is not a positive number of seconds (``None``: none).

    Raises
    ------
    ValidationError
        Naming ``name``.
    """
    if seconds is not None and not (isinstance(seconds, int | float) and seconds > 0):
        raise ValidationError(name, f"must be > 0 seconds, got {seconds!r}")
