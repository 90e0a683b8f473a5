"""The one place where names become library objects.

Reward schemes are the paper's (``svr``, ``isvr``, ``msvr``) and the exploration strategies of
:mod:`apomdp.exploration.strategies` (``rmax``, ``mbie-eb``, ``beb``, ``psrl``, ``isvr-ig``,
``egreedy``, ``oracle``). Their knobs are named in :data:`PARAMS`; a knob with a size is given
in V units (points of ``V(s)``, see :mod:`apomdp.exploration.schemes`) and converted here with
the discount. Knobs not given take the value of :data:`TUNED_DEFAULTS`, chosen on held-out
seeds for the paper's reduced scenario (``benchmarks/tune_exploration.py``).

Errors name the option by its table name (``info_weight``, ``noise_share``); each surface
renders that name its own way (see :mod:`apomdp.config.options`). SARSOP is imported only when
it is built, so naming solvers never loads the compiled kernels.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from apomdp.agent.agent import Planner
from apomdp.agent.schedule import ReplanSchedule, from_period
from apomdp.config.kinds import Real
from apomdp.errors import ParseError, ValidationError, did_you_mean
from apomdp.exploration.schemes import reward_units
from apomdp.exploration.strategies import (
    CountBonusFamily,
    EpsilonGreedyFamily,
    InformationGainFamily,
    OracleFamily,
    PosteriorSamplingFamily,
    RMaxFamily,
)
from apomdp.formats.toml_file import parse_toml, read_toml_text
from apomdp.rewards.bonuses import BEBBonus, MBIEBonus
from apomdp.rewards.schemes import RewardFamily
from apomdp.rewards.state_value import StateValueFamily
from apomdp.scenarios import BUILTIN, Scenario, load_scenario, scenario_from_mapping
from apomdp.simulation.population import PopulationStructure, PopulationUsers
from apomdp.simulation.users import (
    ChangingUsers,
    DeterministicUsers,
    NoisyUsers,
    StochasticUsers,
    UserModel,
)
from apomdp.solvers.mdp import MDPSolver, PolicyIteration, ValueIteration
from apomdp.solvers.qmdp import QMDPSolver

PAPER_REWARDS = ("svr", "isvr", "msvr")
STRATEGIES = ("rmax", "mbie-eb", "beb", "psrl", "isvr-ig", "egreedy", "oracle")
REWARDS = (*PAPER_REWARDS, *STRATEGIES)
#: Rewards a session may use: every one but those needing a simulated user's true dynamics.
SESSION_REWARDS = tuple(r for r in REWARDS if r != "oracle")
SOLVERS = ("qmdp", "sarsop")
MDP_SOLVERS = ("auto", "vi", "pi")
USERS = ("deterministic", "stochastic", "noisy", "drifting", "abrupt", "population")


@dataclass(frozen=True)
class Param:
    """A knob of a reward scheme: its range and what it means."""

    kind: Real
    help: str

    def check(self, key: str, value: float) -> float:
        """``value`` as a float, or a :class:`ValidationError` naming ``key``."""
        return self.kind.check(value, key)


_WEIGHT = Param(Real(0.0, 1e6), "weight of the entropy term, reward units per bit")
_WEIGHT_V = Param(
    Real(0.0, 1e6), "weight in V units per bit (weight per bit = value * (1 - gamma))"
)
#: Knobs of every reward scheme.
PARAMS: dict[str, dict[str, Param]] = {
    "svr": {},
    "isvr": {"info_weight": _WEIGHT, "info_weight_v": _WEIGHT_V},
    "msvr": {"info_weight": _WEIGHT, "info_weight_v": _WEIGHT_V},
    "rmax": {"m": Param(Real(1.0, 1e6), "visits after which a pair is known")},
    "mbie-eb": {"beta_v": Param(Real(0.0, 1e6), "bonus beta/sqrt(n) in V units")},
    "beb": {"beta_v": Param(Real(0.0, 1e6), "bonus beta/(1+n) in V units")},
    "psrl": {
        "pseudo_count": Param(
            Real(0.0, 1e6, lo_open=True),
            "Dirichlet pseudo-count per cell of the sampling posterior",
        )
    },
    "isvr-ig": {"info_weight_v": _WEIGHT_V, "info_weight": _WEIGHT},
    "egreedy": {"epsilon": Param(Real(0.0, 1.0), "probability of a uniformly random action")},
    "oracle": {},
}

#: Defaults of the knobs: the best mean ``t_3`` on held-out seeds (root seed 1000, 500 trials;
#: reported runs use seed 0) of the reduced scenario with the paper's deterministic users, 100
#: iterations, QMDP, t_c = 1, printed by ``benchmarks/tune_exploration.py``. ISVR and MSVR keep
#: the paper's 1 bit per reward unit (20 V units at gamma = 0.95).
TUNED_DEFAULTS: dict[str, dict[str, float]] = {
    "rmax": {"m": 1.0},
    "mbie-eb": {"beta_v": 20.0},
    "beb": {"beta_v": 25.0},
    "psrl": {"pseudo_count": 1e-3},
    "isvr-ig": {"info_weight_v": 7.5},
    "egreedy": {"epsilon": 0.03},
}

_COUNT_BONUSES: dict[str, MBIEBonus | BEBBonus] = {"mbie-eb": MBIEBonus(), "beb": BEBBonus()}


class ParamError(ValidationError):
    """A bad knob of a reward (``field`` is the knob); surfaces name it ``params.<knob>``."""


def unknown_reward(name: object) -> ValidationError:
    """The error for a reward name that is not registered."""
    return ValidationError(
        "reward",
        f"unknown reward {name!r} ({did_you_mean(name, [*PAPER_REWARDS, *STRATEGIES])}choose "
        f"from {', '.join(PAPER_REWARDS)}) or exploration strategy ({', '.join(STRATEGIES)})",
    )


def check_params(name: str, params: Mapping[str, float] | None) -> dict[str, float]:
    """Validate knob values for reward ``name`` (unknown keys and ranges name the key)."""
    if name not in PARAMS:
        raise unknown_reward(name)
    allowed = PARAMS[name]
    out: dict[str, float] = {}
    for key, value in (params or {}).items():
        if key not in allowed:
            what = ", ".join(allowed) if allowed else "none"
            raise ParamError(key, f"unknown parameter for {name} (allowed: {what})")
        try:
            out[key] = allowed[key].check(key, value)
        except ValidationError as e:
            raise ParamError(key, e.message) from None
    return out


def reward_family(
    name: str,
    info_weight: float | None = None,
    params: Mapping[str, float] | None = None,
    discount: float = 0.95,
) -> RewardFamily:
    """The reward scheme called ``name`` with its knobs.

    Parameters
    ----------
    name
        A name from :data:`REWARDS`.
    info_weight
        ISVR/MSVR entropy weight in reward units per bit (the ``info_weight`` option); the
        same as ``params["info_weight"]``.
    params
        Knob values (see :data:`PARAMS`); missing ones take :data:`TUNED_DEFAULTS`.
    discount
        ``gamma``, to convert V-unit knobs.

    Raises
    ------
    ValidationError
        For an unknown name or knob, an out-of-range value or contradicting knobs.
    """
    if name not in REWARDS:
        raise unknown_reward(name)
    p = check_params(name, params)
    if info_weight is not None:
        if name == "svr" and info_weight != 0:
            raise ValidationError("info_weight", "svr has no information term; use isvr")
        if name not in ("svr", "isvr", "msvr", "isvr-ig"):
            raise ValidationError("info_weight", f"{name} has no information term")
        if "info_weight" in p and p["info_weight"] != info_weight:
            raise ValidationError("info_weight", "given twice with different values")
        p["info_weight"] = _WEIGHT.check("info_weight", info_weight)
    if "info_weight" in p and "info_weight_v" in p:
        raise ParamError("info_weight_v", "give info_weight or info_weight_v, not both")
    if name in PAPER_REWARDS:
        if name == "svr":
            return StateValueFamily("svr", 1, 0.0)
        beta = p.get("info_weight", 1.0)
        if "info_weight_v" in p:
            beta = reward_units(p["info_weight_v"], discount)
        return StateValueFamily(name, 3 if name == "msvr" else 1, beta)
    knobs = {**TUNED_DEFAULTS.get(name, {}), **p}
    if name == "rmax":
        return RMaxFamily(knobs["m"], discount)
    if name in _COUNT_BONUSES:
        return CountBonusFamily(_COUNT_BONUSES[name], knobs["beta_v"], discount)
    if name == "psrl":
        return PosteriorSamplingFamily(knobs["pseudo_count"])
    if name == "isvr-ig":
        weight_v = knobs["info_weight_v"]
        if "info_weight" in p:
            weight_v = p["info_weight"] / (1.0 - discount)
        return InformationGainFamily(weight_v, discount)
    if name == "egreedy":
        return EpsilonGreedyFamily(knobs["epsilon"])
    return OracleFamily()


def mdp_solver(name: str, tolerance: float = 1e-3, max_iterations: int = 100) -> MDPSolver | None:
    """``auto`` (None: let QMDP choose), ``vi`` or ``pi``."""
    if name == "auto":
        return None
    if name == "vi":
        return ValueIteration(tolerance, max_iterations)
    if name == "pi":
        return PolicyIteration()
    raise ValidationError(
        "mdp_solver",
        f"unknown {name!r} ({did_you_mean(name, MDP_SOLVERS)}choose from {', '.join(MDP_SOLVERS)})",
    )


def planner(
    name: str, mdp: MDPSolver | None = None, warm_start: bool = True, **sarsop: Any
) -> Planner:
    """The POMDP solver called ``name``: ``qmdp`` (on ``mdp``) or ``sarsop`` (configured by the
    :class:`~apomdp.solvers.sarsop.SARSOPSolver` fields in ``sarsop``)."""
    if name == "qmdp":
        if sarsop:
            raise ValidationError(next(iter(sarsop)), "only applies to solver sarsop")
        return QMDPSolver(mdp, warm_start)
    if name == "sarsop":
        from apomdp.solvers.sarsop import SARSOPSolver

        return SARSOPSolver(warm_start=warm_start, **sarsop)
    raise ValidationError(
        "solver",
        f"unknown solver {name!r} ({did_you_mean(name, SOLVERS)}choose from {', '.join(SOLVERS)})",
    )


def users(
    name: str,
    support: int | None = None,
    concentration: float = 1.0,
    noise_share: float = 0.3,
    noise_support: int = 3,
    drift: float = 0.01,
    change_at: int = 50,
    types: int = 4,
    type_noise: float = 0.1,
    population_seed: int = 0,
    structure: PopulationStructure | None = None,
) -> UserModel:
    """``deterministic`` (the paper's), ``stochastic``, ``noisy``, ``drifting``, ``abrupt`` or
    ``population``.

    ``stochastic``: ``support`` next states per pair (all) from ``Dir(concentration)``;
    ``noisy``: a share ``noise_share`` of the pairs react uniformly over ``noise_support``
    states; ``drifting``: each pair re-draws its destination with probability ``drift`` after
    every step; ``abrupt``: a new random user after ``change_at`` steps; ``population``: each
    user one of ``types`` types drawn from ``population_seed`` (deterministic, or stochastic
    with ``support`` and ``concentration`` when ``support`` is given), with a share
    ``type_noise`` of its pairs its own (:class:`~apomdp.simulation.population.PopulationUsers`;
    with a ``structure``, the types change only what each action affects; other users ignore
    it). (Which knob applies to which users is the option table's business,
    :mod:`apomdp.config.fields`.)
    """
    if name == "deterministic":
        return DeterministicUsers()
    if name == "stochastic":
        return StochasticUsers(support, concentration)
    if name == "noisy":
        return NoisyUsers(noise_share, noise_support)
    if name == "drifting":
        return ChangingUsers(drift=drift)
    if name == "abrupt":
        return ChangingUsers(change_at=change_at)
    if name == "population":
        return PopulationUsers(
            types, type_noise, support, concentration, population_seed, structure
        )
    raise ValidationError(
        "users", f"unknown {name!r} ({did_you_mean(name, USERS)}choose from {', '.join(USERS)})"
    )


def schedule(replan_every: int) -> ReplanSchedule:
    """``t_c``: 0 never, n every n steps."""
    return from_period(replan_every)


def scenario(spec: str) -> Scenario:
    """A built-in scenario name or the path of a TOML scenario file."""
    return load_scenario(spec)


def scenario_spec(spec: str | os.PathLike[str]) -> str | dict[str, Any]:
    """What a session is created with: a built-in scenario's name, or a scenario file's content.

    Parameters
    ----------
    spec
        A path (``os.PathLike``) is a scenario file. A string is a file if it is not a built-in
        name and names an existing file or ends in ``.toml``; any other string is returned as
        it is, a name for the service to look up (it refuses an unknown one).

    Returns
    -------
    str or dict
        The name, or the file's parsed TOML (a scenario object, checked here like
        :func:`~apomdp.scenarios.load_scenario` checks it).

    Raises
    ------
    ValidationError
        Naming ``scenario``, for a missing or unreadable file, invalid TOML or invalid content
        (the message names the file, its line and the key).
    """
    if isinstance(spec, str) and spec in BUILTIN:
        return spec
    path = Path(spec)
    if isinstance(spec, str) and not path.is_file() and path.suffix.lower() != ".toml":
        return spec
    where = os.fspath(spec)
    text = read_toml_text(path, "scenario")
    try:
        data = parse_toml(text, where)
        scenario_from_mapping(data, source=path.name)
    except ParseError as e:
        raise ValidationError("scenario", str(e)) from None
    return data
