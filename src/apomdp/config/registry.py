"""The one place where names given on the command line become library objects."""

from __future__ import annotations

import tomllib
from pathlib import Path

from apomdp.agent.schedule import ReplanSchedule, from_period
from apomdp.core.rewards import StateValueFamily
from apomdp.errors import ParseError, ValidationError
from apomdp.simulation.scenarios import BUILTIN, Scenario, builtin, scenario_from_mapping
from apomdp.simulation.users import DeterministicUsers, StochasticUsers, UserModel
from apomdp.solvers.mdp import MDPSolver, PolicyIteration, ValueIteration
from apomdp.solvers.qmdp import QMDPSolver
from apomdp.solvers.sarsop import SARSOPSolver

REWARDS = ("svr", "isvr", "msvr")
SOLVERS = ("qmdp", "sarsop")
MDP_SOLVERS = ("auto", "vi", "pi")
USERS = ("deterministic", "stochastic")


def reward_family(name: str, info_weight: float | None = None) -> StateValueFamily:
    """``svr`` (no bonus), ``isvr`` (entropy bonus), ``msvr`` (3 random V's + bonus)."""
    if name not in REWARDS:
        raise ValidationError(
            "reward", f"unknown reward {name!r} (choose from {', '.join(REWARDS)})"
        )
    if info_weight is not None and name == "svr" and info_weight != 0:
        raise ValidationError("info-weight", "svr has no information term; use isvr")
    beta = 0.0 if name == "svr" else (1.0 if info_weight is None else info_weight)
    return StateValueFamily(name, 3 if name == "msvr" else 1, beta)


def mdp_solver(name: str, tolerance: float, max_iterations: int) -> MDPSolver | None:
    """``auto`` (None: let QMDP choose), ``vi`` or ``pi``."""
    if name == "auto":
        return None
    if name == "vi":
        return ValueIteration(tolerance, max_iterations)
    if name == "pi":
        return PolicyIteration()
    raise ValidationError("mdp-solver", f"unknown {name!r} (choose from {', '.join(MDP_SOLVERS)})")


def planner(
    name: str,
    mdp: MDPSolver | None = None,
    warm_start: bool = True,
    precision: float = 1e-3,
    timeout: float | None = None,
) -> QMDPSolver | SARSOPSolver:
    """The POMDP solver called ``name`` (``qmdp`` or ``sarsop``)."""
    if name == "qmdp":
        return QMDPSolver(mdp, warm_start)
    if name == "sarsop":
        return SARSOPSolver(precision=precision, timeout=timeout)
    raise ValidationError("solver", f"unknown solver {name!r} (choose from {', '.join(SOLVERS)})")


def users(name: str, support: int | None = None, concentration: float = 1.0) -> UserModel:
    """``deterministic`` (the paper's) or ``stochastic``."""
    if name == "deterministic":
        return DeterministicUsers()
    if name == "stochastic":
        return StochasticUsers(support, concentration)
    raise ValidationError("users", f"unknown {name!r} (choose from {', '.join(USERS)})")


def schedule(replan_every: int) -> ReplanSchedule:
    """``t_c``: 0 never, n every n steps."""
    return from_period(replan_every)


def scenario(spec: str) -> Scenario:
    """A built-in scenario name or the path of a TOML scenario file."""
    if spec in BUILTIN:
        return builtin(spec)
    path = Path(spec)
    if path.suffix.lower() != ".toml":
        return builtin(spec)  # raises the "unknown scenario" message
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValidationError("scenario", f"file not found: {spec}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ValidationError("scenario", f"cannot read {spec}: {e}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ParseError(spec, f"invalid TOML: {e}") from None
    return scenario_from_mapping(data, source=path.name)
