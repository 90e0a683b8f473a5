"""The option table: every knob of an αPOMDP condition or session, declared once.

Each :class:`Knob` gives a name (the spec key and the session field; the command-line flag is
``--name-with-dashes``), a value kind with its range (:mod:`apomdp.config.kinds`), a default,
a help text, the surfaces that show it, and when it applies. From this table come

- the command-line options of ``simulate``, ``table1``, ``conduct`` and ``interact``
  (:mod:`apomdp.cli.options`),
- the checks of experiment-spec keys (:mod:`apomdp.config.spec`),
- the service's request model, its OpenAPI schema and its checks (:mod:`apomdp.http.models`,
  :mod:`apomdp.config.session`),

and every error message names the knob the way its surface spells it. :func:`check_options`
(:mod:`apomdp.config.options`) checks values against it and refuses an option given where it
does not apply (``--vi-tolerance`` with ``--solver sarsop``), instead of ignoring it; one
function per target then builds the library objects (:mod:`apomdp.config.build`).

Adding a knob: one entry here, plus the code that uses it in :mod:`apomdp.config.build`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from apomdp.config.kinds import (
    Choice,
    Flag,
    Integer,
    Kind,
    Params,
    Real,
    ScenarioRef,
    SpawnKey,
    Text,
    ValuesSpec,
)
from apomdp.priors.population import PRIOR_KINDS


class Surface(StrEnum):
    """Where a knob is offered."""

    CLI = "cli"  #: ``simulate``, ``table1``, ``conduct`` options
    SPEC = "spec"  #: experiment-spec keys
    SESSION = "session"  #: the service's session fields (and ``interact`` options)


ALL = frozenset(Surface)
OFFLINE = frozenset((Surface.CLI, Surface.SPEC))
SESSION_ONLY = frozenset((Surface.SESSION,))


@dataclass(frozen=True)
class Applies:
    """When a knob applies: a test on the other values, and its description for messages.

    A knob given where its test fails is refused with ``only applies <text>``.
    """

    text: str
    test: Callable[[Mapping[str, Any]], bool]

    @classmethod
    def when(cls, key: str, *values: str) -> Applies:
        """Applies when ``key`` is one of ``values`` (e.g. ``solver`` is ``qmdp``)."""
        shown = " or ".join(values)
        text = f"to {shown} {key}" if key == "users" else f"to {key} {shown}"
        return cls(text, lambda v: v.get(key) in values)


#: ``Knob.session_default`` when it is the knob's ``default``.
_SAME: Any = object()


@dataclass(frozen=True)
class Knob:
    """One option.

    Parameters
    ----------
    name
        Spec key and session field; ``--name-with-dashes`` on the command line.
    kind
        Value type and range.
    default
        Value when not given (``None``: "the library decides", stated in ``help``).
    help
        One line for ``--help``, the spec docs and the OpenAPI schema.
    surfaces
        Where it is offered.
    applies
        When it applies (``None``: always).
    flag
        A switch's command-line flag when it is not ``--name`` (``warm_start`` is
        ``--cold-start``, which sets it to false).
    metavar
        Command-line placeholder.
    session_default
        The session's default when it differs (``seed``: drawn at random when needed).
    unset
        What leaving it out means when its default is ``None``, for ``--help`` (``"the
        scenario's"``).
    """

    name: str
    kind: Kind
    default: Any
    help: str
    surfaces: frozenset[Surface] = ALL
    applies: Applies | None = None
    flag: str | None = None
    metavar: str | None = None
    session_default: Any = field(default=_SAME, repr=False)
    unset: str | None = None

    def __post_init__(self) -> None:
        if self.session_default is _SAME:
            object.__setattr__(self, "session_default", self.default)

    @property
    def cli_flag(self) -> str:
        """``--name-with-dashes`` (or the declared flag)."""
        return self.flag or "--" + self.name.replace("_", "-")

    def default_for(self, surface: Surface) -> Any:
        """The default on ``surface``."""
        return self.session_default if surface is Surface.SESSION else self.default


def _registry_names(attr: str) -> Callable[[], tuple[str, ...]]:
    def names() -> tuple[str, ...]:
        from apomdp.config import registry

        return tuple(getattr(registry, attr))

    return names


_SOLVER_QMDP = Applies.when("solver", "qmdp")
_SOLVER_SARSOP = Applies.when("solver", "sarsop")
_VI = Applies(
    "to solver qmdp with mdp_solver vi",
    lambda v: v.get("solver") == "qmdp" and v.get("mdp_solver") == "vi",
)
#: Rewards with an information term weighted by ``info_weight`` (svr accepts 0).
INFO_REWARDS = ("svr", "isvr", "msvr", "isvr-ig")
_INFO = Applies(
    f"to rewards with an information term ({', '.join(INFO_REWARDS[1:])})",
    lambda v: v.get("reward") in INFO_REWARDS,
)

#: Every knob, in the order of ``--help`` and of a spec grid's expansion (the last varies
#: fastest).
KNOBS: tuple[Knob, ...] = (
    Knob("scenario", ScenarioRef(), "reduced",
         "reduced | full | real | riverswim | sixarms | chain | path to a scenario .toml",
         metavar="NAME|FILE", session_default=None),
    Knob("solver", Choice("solver", _registry_names("SOLVERS")), "qmdp", "POMDP solver"),
    Knob("reward", Choice("reward", _registry_names("REWARDS")), "isvr",
         "reward scheme (svr, isvr, msvr) or exploration strategy"),
    Knob("params", Params(), None,
         "knobs of the reward: isvr/msvr info_weight_v; rmax m; mbie-eb and beb beta_v; psrl "
         "pseudo_count; isvr-ig info_weight_v; egreedy epsilon (V units: points of V; "
         "default: the tuned values)", surfaces=frozenset((Surface.CLI, Surface.SESSION)),
         flag="--param", metavar="KEY=VALUE"),
    Knob("replan_every", Integer(0), 1, "re-solve every T_C steps; 0 = never",
         metavar="T_C"),
    Knob("value_period", Integer(0), 0,
         "redraw the random V(s) every T_V steps, the paper's t_V(s); 0 = never",
         surfaces=OFFLINE, metavar="T_V"),
    Knob("observation_accuracy", Real(0.0, 1.0, lo_open=True), 1.0,
         "each state variable is observed correctly with probability P, else as another "
         "level; below 1 the agent keeps an exact belief", surfaces=OFFLINE, metavar="P"),
    Knob("users", Choice("user model", _registry_names("USERS")), "deterministic",
         "simulated users: the paper's deterministic ones, stochastic, noisy, drifting, "
         "abrupt, or a population of user types", surfaces=OFFLINE),
    Knob("support", Integer(1), None,
         "stochastic users: next states per (s, a) (default: all); population: stochastic "
         "types with that support (default: deterministic types)",
         surfaces=OFFLINE, applies=Applies.when("users", "stochastic", "population")),
    Knob("concentration", Real(0.0, 1e6, lo_open=True), 1.0,
         "stochastic users and stochastic population types: Dirichlet concentration",
         surfaces=OFFLINE, applies=Applies.when("users", "stochastic", "population")),
    Knob("noise_share", Real(0.0, 1.0), 0.3, "noisy users: share of random pairs",
         surfaces=OFFLINE, applies=Applies.when("users", "noisy")),
    Knob("noise_support", Integer(1), 3, "noisy users: states a random pair reacts into",
         surfaces=OFFLINE, applies=Applies.when("users", "noisy")),
    Knob("drift", Real(0.0, 1.0), 0.01,
         "drifting users: per-step probability that a pair changes", surfaces=OFFLINE,
         applies=Applies.when("users", "drifting")),
    Knob("change_at", Integer(1), 50, "abrupt users: step of the change to a new user",
         surfaces=OFFLINE, applies=Applies.when("users", "abrupt")),
    Knob("types", Integer(1, 10**6), 4,
         "population users: number of user types, drawn from the seed and shared by all "
         "trials", surfaces=OFFLINE, applies=Applies.when("users", "population")),
    Knob("type_noise", Real(0.0, 1.0), 0.1,
         "population users: share of each user's (s, a) pairs that react unlike its type",
         surfaces=OFFLINE, applies=Applies.when("users", "population")),
    Knob("population_prior", Choice("population prior", PRIOR_KINDS), "none",
         "none: every user from the flat prior (the paper); pooled: an empirical-Bayes "
         "Dirichlet per (s, a) from the earlier users; mixture: latent user types fit from "
         "the earlier users, the new user's type posterior updated every step",
         session_default=None, unset="mixture in a population, else none"),
    Knob("wave", Integer(1, 10**7), 50,
         "population prior: users per wave; each wave's prior is fit from the users of the "
         "earlier waves", surfaces=OFFLINE,
         applies=Applies("with a population prior",
                         lambda v: v.get("population_prior", "none") != "none")),
    Knob("forgetting", Real(0.0, 1.0, lo_open=True), 1.0,
         "decay the counts by L at every sample; 1 = no forgetting", metavar="L"),
    Knob("forgetting_mode", Choice("forgetting mode", ("pair", "global")), "pair",
         "pair: decay the sampled pair; global: decay every pair",
         applies=Applies("with forgetting < 1", lambda v: v.get("forgetting", 1.0) < 1.0)),
    Knob("window", Integer(1), None, "learn from the last W steps only (default: all)",
         metavar="W"),
    Knob("factored", Flag(), False,
         "learn one factor per state variable (parents from the scenario's [parents], else "
         "each variable its own)"),
    Knob("effects", Flag(), False,
         "factored: assume the scenario's [effects] (a variable an action does not change "
         "keeps its level, so it needs no learning)",
         applies=Applies("with --factored", lambda v: bool(v.get("factored", False)))),
    Knob("discount", Real(0.0, 1.0, hi_open=True), 0.95, "discount factor gamma"),
    Knob("prior", Real(0.0, 1e6, lo_open=True), 1e-3, "pseudo-count per transition cell"),
    Knob("info_weight", Real(0.0, 1e6), None,
         "weight of the entropy term, reward units per bit (default: 1 for isvr/msvr, the "
         "paper's; 0 for svr)", applies=_INFO),
    Knob("mdp_solver", Choice("MDP solver", ("auto", "vi", "pi")), "auto",
         "how QMDP solves the MDP: auto (exact policy iteration up to 128 states, else value "
         "iteration), vi, pi", applies=_SOLVER_QMDP),
    Knob("vi_tolerance", Real(0.0, 1e6, lo_open=True), 1e-3,
         "value iteration tolerance (the paper's 0.001)", applies=_VI),
    Knob("vi_max_iterations", Integer(1, 10**7), 100,
         "value iteration sweep cap (the paper's 100)", applies=_VI),
    Knob("warm_start", Flag(), True,
         "start every re-plan from the previous solution (--cold-start: from scratch)",
         flag="--cold-start"),
    Knob("precision", Real(0.0, 1e6, lo_open=True), 1e-3,
         "SARSOP: target gap at the root belief", applies=_SOLVER_SARSOP),
    Knob("timeout", Real(0.0, 1e9, lo_open=True), None,
         "SARSOP: seconds per solve (default: none; a time limit makes results depend on the "
         "machine's speed, prefer max_trials)", applies=_SOLVER_SARSOP, metavar="SECONDS"),
    Knob("max_trials", Integer(1, 10**9), None,
         "SARSOP: sampling trials per solve (default: none)", applies=_SOLVER_SARSOP,
         metavar="N"),
    Knob("max_alpha_vectors", Integer(1, 10**7), None,
         "SARSOP: stop a solve once its lower bound holds this many alpha vectors after "
         "pruning, a memory cap (default: none)", applies=_SOLVER_SARSOP, metavar="K"),
    Knob("trials", Integer(1, 10**7), 1000, "trials", surfaces=OFFLINE),
    Knob("iterations", Integer(1, 10**7), 100, "iterations per trial", surfaces=OFFLINE),
    Knob("seed", Integer(0, 2**63 - 1), 0,
         "root seed; trial i uses SeedSequence(seed, spawn_key=(i,)) (sessions: of the random "
         "V(s) and of psrl / egreedy; drawn and recorded if needed and absent)",
         session_default=None, unset="drawn at random and recorded when needed"),
    Knob("values", ValuesSpec(), None,
         "overrides the scenario's V(s): an expression such as '10*satisfaction - "
         "abs(volume - 2)' (docs/scenarios.md), S numbers, or {functions, weights}; without "
         "values, a scenario with random V(s) draws them from the seed", surfaces=SESSION_ONLY,
         metavar="EXPR", unset="the scenario's"),
    Knob("replan", Choice("re-planning mode", ("background", "sync")), "background",
         "background: replies never wait for a solve; sync: re-plan before replying (exactly "
         "reproducible)", surfaces=SESSION_ONLY),
    Knob("spawn_key", SpawnKey(), (),
         "spawn key of the session's SeedSequence(seed, spawn_key); [i] gives the streams of "
         "trial i of 'apomdp simulate --seed SEED'", surfaces=SESSION_ONLY),
    Knob("population", Text(), None,
         "join this named population of sessions (1 to 64 letters, digits, '_', '.' or '-'): "
         "the session's prior is fit from the population's sessions as of its creation (see "
         "population_prior)", surfaces=SESSION_ONLY, metavar="NAME", unset="none"),
)  # fmt: skip

#: The knobs by name.
BY_NAME: dict[str, Knob] = {k.name: k for k in KNOBS}


def knobs(surface: Surface) -> tuple[Knob, ...]:
    """The knobs offered on ``surface``, in table order."""
    return tuple(k for k in KNOBS if surface in k.surfaces)
