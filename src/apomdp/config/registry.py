"""The one place where names given on the command line become library objects.

Reward schemes are the paper's (``svr``, ``isvr``, ``msvr``) and the exploration strategies of
:mod:`apomdp.core.exploration` (``rmax``, ``mbie-eb``, ``beb``, ``psrl``, ``isvr-ig``,
``egreedy``, ``oracle``). Their knobs are named in :data:`PARAMS`; a knob with a size is given
in V units (points of ``V(s)``, see :mod:`apomdp.core.exploration`) and converted here with
the discount. Knobs not given take the value of :data:`TUNED_DEFAULTS`, chosen on held-out
seeds for the paper's reduced scenario (``benchmarks/tune_exploration.py``).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from apomdp.agent.schedule import ReplanSchedule, from_period
from apomdp.core.exploration import (
    CountBonusFamily,
    EpsilonGreedyFamily,
    InformationGainFamily,
    OracleFamily,
    PosteriorSamplingFamily,
    RMaxFamily,
    reward_units,
)
from apomdp.core.learning import FORGETTING_MODES as FORGETTING_MODES
from apomdp.core.learning import Learning
from apomdp.core.rewards import RewardFamily, StateValueFamily
from apomdp.errors import ParseError, ValidationError
from apomdp.simulation.scenarios import BUILTIN, Scenario, builtin, scenario_from_mapping
from apomdp.simulation.users import (
    ChangingUsers,
    DeterministicUsers,
    NoisyUsers,
    StochasticUsers,
    UserModel,
)
from apomdp.solvers.mdp import MDPSolver, PolicyIteration, ValueIteration
from apomdp.solvers.qmdp import QMDPSolver
from apomdp.solvers.sarsop import SARSOPSolver

PAPER_REWARDS = ("svr", "isvr", "msvr")
STRATEGIES = ("rmax", "mbie-eb", "beb", "psrl", "isvr-ig", "egreedy", "oracle")
REWARDS = (*PAPER_REWARDS, *STRATEGIES)
SOLVERS = ("qmdp", "sarsop")
MDP_SOLVERS = ("auto", "vi", "pi")
USERS = ("deterministic", "stochastic", "noisy", "drifting", "abrupt")


@dataclass(frozen=True)
class Param:
    """A knob of a reward scheme: its range and what it means."""

    lo: float
    hi: float
    help: str
    lo_open: bool = False

    def check(self, key: str, value: float) -> float:
        """``value`` as a float, or a :class:`ValidationError` naming ``key``."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValidationError(key, f"must be a number, got {value!r}")
        x = float(value)
        ok = math.isfinite(x) and (x > self.lo if self.lo_open else x >= self.lo) and x <= self.hi
        if not ok:
            lo = f"({self.lo:g}" if self.lo_open else f"[{self.lo:g}"
            raise ValidationError(key, f"must be in {lo}, {self.hi:g}], got {value!r}")
        return x


_WEIGHT = Param(0.0, 1e6, "weight of the entropy term, reward units per bit")
_WEIGHT_V = Param(0.0, 1e6, "weight in V units per bit (weight per bit = value * (1 - gamma))")
#: Knobs of every reward scheme.
PARAMS: dict[str, dict[str, Param]] = {
    "svr": {},
    "isvr": {"info_weight": _WEIGHT, "info_weight_v": _WEIGHT_V},
    "msvr": {"info_weight": _WEIGHT, "info_weight_v": _WEIGHT_V},
    "rmax": {"m": Param(1.0, 1e6, "visits after which a pair is known")},
    "mbie-eb": {"beta_v": Param(0.0, 1e6, "bonus beta/sqrt(n) in V units")},
    "beb": {"beta_v": Param(0.0, 1e6, "bonus beta/(1+n) in V units")},
    "psrl": {
        "pseudo_count": Param(
            0.0, 1e6, "Dirichlet pseudo-count per cell of the sampling posterior", lo_open=True
        )
    },
    "isvr-ig": {"info_weight_v": _WEIGHT_V, "info_weight": _WEIGHT},
    "egreedy": {"epsilon": Param(0.0, 1.0, "probability of a uniformly random action")},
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


def unknown_reward(name: object) -> ValidationError:
    """The error for a reward name that is not registered."""
    return ValidationError(
        "reward",
        f"unknown reward {name!r} (choose from {', '.join(PAPER_REWARDS)}) "
        f"or exploration strategy ({', '.join(STRATEGIES)})",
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
            raise ValidationError(key, f"unknown parameter for {name} (allowed: {what})")
        out[key] = allowed[key].check(key, value)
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
        ISVR/MSVR entropy weight in reward units per bit (the ``--info-weight`` option); the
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
            raise ValidationError("info-weight", "svr has no information term; use isvr")
        if name not in ("svr", "isvr", "msvr", "isvr-ig"):
            raise ValidationError("info-weight", f"{name} has no information term")
        if "info_weight" in p and p["info_weight"] != info_weight:
            raise ValidationError("info-weight", "given twice with different values")
        p["info_weight"] = _WEIGHT.check("info-weight", info_weight)
    if "info_weight" in p and "info_weight_v" in p:
        raise ValidationError("info_weight_v", "give info_weight or info_weight_v, not both")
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
    if name in ("mbie-eb", "beb"):
        return CountBonusFamily(name, knobs["beta_v"], discount)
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


def learning(
    prior: float = 1e-3,
    forgetting: float | None = None,
    forgetting_mode: str = "pair",
    window: int | None = None,
    factored: bool = False,
) -> Learning:
    """The learner options (``forgetting`` ``None`` or 1: none)."""
    if forgetting_mode not in FORGETTING_MODES:
        raise ValidationError(
            "forgetting-mode",
            f"unknown {forgetting_mode!r} (choose from {', '.join(FORGETTING_MODES)})",
        )
    return Learning(
        prior=prior,
        forgetting=1.0 if forgetting is None else forgetting,
        forgetting_mode=forgetting_mode,
        window=window,
        factored=factored,
    )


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
    max_iterations: int | None = None,
) -> QMDPSolver | SARSOPSolver:
    """The POMDP solver called ``name`` (``qmdp`` or ``sarsop``)."""
    if name == "qmdp":
        return QMDPSolver(mdp, warm_start)
    if name == "sarsop":
        return SARSOPSolver(precision=precision, timeout=timeout, max_iterations=max_iterations)
    raise ValidationError("solver", f"unknown solver {name!r} (choose from {', '.join(SOLVERS)})")


#: Defaults of the harder users.
NOISE_SHARE, NOISE_SUPPORT, DRIFT, CHANGE_AT = 0.3, 3, 0.01, 50


def users(
    name: str,
    support: int | None = None,
    concentration: float = 1.0,
    noise_share: float | None = None,
    noise_support: int | None = None,
    drift: float | None = None,
    change_at: int | None = None,
) -> UserModel:
    """``deterministic`` (the paper's), ``stochastic``, ``noisy``, ``drifting`` or ``abrupt``.

    ``noisy``: a share ``noise_share`` (0.3) of the pairs react uniformly over
    ``noise_support`` (3) states; ``drifting``: each pair re-draws its destination with
    probability ``drift`` (0.01) after every step; ``abrupt``: a new random user after
    ``change_at`` (50) steps.
    """
    for key, value, owner in (
        ("noise_share", noise_share, "noisy"),
        ("noise_support", noise_support, "noisy"),
        ("drift", drift, "drifting"),
        ("change_at", change_at, "abrupt"),
    ):
        if value is not None and name != owner:
            raise ValidationError(key.replace("_", "-"), f"only applies to {owner} users")
    if name == "deterministic":
        return DeterministicUsers()
    if name == "stochastic":
        return StochasticUsers(support, concentration)
    if name == "noisy":
        return NoisyUsers(
            NOISE_SHARE if noise_share is None else noise_share,
            NOISE_SUPPORT if noise_support is None else noise_support,
        )
    if name == "drifting":
        return ChangingUsers(drift=DRIFT if drift is None else drift)
    if name == "abrupt":
        return ChangingUsers(change_at=CHANGE_AT if change_at is None else change_at)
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
