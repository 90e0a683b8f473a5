"""What the service reports: the reply to a step, a session's status, its learned model.

Plain frozen data, so the HTTP adapter (and any other front end) serialises it without
reaching into a live session.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class StepResult:
    """The reply to one step.

    Attributes
    ----------
    action, action_name
        What the robot should do now.
    step
        Number of accepted steps, this one included (1-based).
    policy_version
        Version of the policy that chose the action (1 = the initial one).
    reward
        Model reward ``R(s, a)`` of the action at this state, at the time of acting.
    mean_entropy
        Mean transition entropy ``H(T)`` of the model at the time of acting.
    """

    action: int
    action_name: str
    step: int
    policy_version: int
    reward: float
    mean_entropy: float


@dataclass(frozen=True)
class SessionPopulation:
    """A session's population and the prior it started from.

    Attributes
    ----------
    name
        The population.
    kind
        The prior's kind: ``none`` (joined without using it), ``pooled`` or ``mixture``.
    members
        How many sessions the prior was fit from (0: the flat prior).
    member_steps
        Their steps used, in all.
    prior
        The prior's description (kind, users, types, weights, prior_cells), ``None`` for the
        flat prior.
    type_posterior
        A mixture's posterior over the types now, ``P(k | N)`` (``None`` otherwise).
    digest
        A short hash of the prior's arrays (``None`` for the flat prior).
    """

    name: str
    kind: str
    members: int
    member_steps: int
    prior: dict[str, Any] | None
    type_posterior: tuple[float, ...] | None
    digest: str | None


@dataclass(frozen=True)
class PopulationSummary:
    """What :meth:`SessionService.population` reports.

    Attributes
    ----------
    name
        The population.
    n_states, n_actions
        Its sessions' model shape.
    sessions
        ``(id, steps)`` of its stored sessions, oldest first.
    samples
        Their transitions, in all (``steps - 1`` each).
    kind
        The kind of :attr:`next_prior`.
    next_prior
        What a session created now would start from (its description), ``None``: the flat
        prior (no session has a transition yet, or kind ``none``).
    """

    name: str
    n_states: int
    n_actions: int
    sessions: tuple[tuple[str, int], ...]
    samples: int
    kind: str
    next_prior: dict[str, Any] | None


@dataclass(frozen=True)
class SessionStatus:
    """What :meth:`SessionService.get` reports about a session.

    ``solve`` describes the solve of the acting policy (``solver``, ``stopped``, ``seconds``
    and the solver's own figures: SARSOP's root bounds, QMDP's MDP residual); ``population``
    the session's population and prior (``None``: it is in none).
    """

    id: str
    created: float
    config: dict[str, Any]
    scenario: str
    variables: dict[str, int]
    actions: tuple[str, ...]
    n_states: int
    steps: int
    samples: int
    mean_entropy: float
    top3_share: float | None
    policy_version: int
    policy_digest: str
    replanning: bool
    last_observation: tuple[int, ...] | None
    last_action: int | None
    replay_mismatches: int
    values: dict[str, Any] = field(repr=False, default_factory=dict)
    reward: str = "isvr"
    reward_params: dict[str, Any] = field(default_factory=dict)
    learning: dict[str, Any] = field(default_factory=dict)
    solve: dict[str, Any] = field(default_factory=dict)
    population: SessionPopulation | None = None


@dataclass(frozen=True)
class FactorTable:
    """One variable's learned factor of a factored model.

    Attributes
    ----------
    variable
        Its name.
    parents
        The names of the variables its next level depends on.
    counts
        ``N_v[a][c][l]``: action, parent configuration (C order over ``parents``), next level.
    """

    variable: str
    parents: tuple[str, ...]
    counts: tuple[tuple[tuple[float, ...], ...], ...]


@dataclass(frozen=True)
class ModelSnapshot:
    """The learned counts.

    Attributes
    ----------
    n_states, n_actions, prior
        Sizes and the pseudo-count per cell.
    samples
        Transitions integrated.
    cells
        Flat learners: the observed cells ``(action, state, next_state, count)`` of the
        effective counts (after forgetting, inside the window); a count is an ``int`` when
        it is a whole number. Empty for a factored model.
    effective_samples
        Total effective count (equal to ``samples`` without forgetting or a window).
    factors
        A factored model's tables (empty for a flat one).
    """

    n_states: int
    n_actions: int
    prior: float
    samples: int
    cells: tuple[tuple[int, int, int, int | float], ...]
    effective_samples: float = 0.0
    factors: tuple[FactorTable, ...] = ()


@dataclass(frozen=True)
class VariableInfo:
    """One state variable, as the dashboard shows it.

    Attributes
    ----------
    name, levels
        Its name and number of levels (``1..levels``).
    labels
        The names of its levels in level order, or ``None`` (levels shown as numbers).
    """

    name: str
    levels: int
    labels: tuple[str, ...] | None


@dataclass(frozen=True)
class StepRecord:
    """One accepted step of a session's history.

    Attributes
    ----------
    step
        Its number (1-based).
    at
        Wall time it was accepted (seconds since the epoch).
    observation
        The user's observed state, 1-based levels in the scenario's variable order.
    action, action_name
        The action answered.
    reward, mean_entropy, policy_version
        As the step answered them (see :class:`StepResult`).
    value
        The true value ``V_w(s) = sum_k w_k V_k(s)`` of the observed state under the session's
        value functions, or ``None`` if it is not a finite number.
    """

    step: int
    at: float
    observation: tuple[int, ...]
    action: int
    action_name: str
    reward: float
    mean_entropy: float
    policy_version: int
    value: float | None


@dataclass(frozen=True)
class SessionHistory:
    """What :meth:`SessionService.history` reports: a session's figures now and its steps.

    Attributes
    ----------
    id, scenario, reward
        The session, its scenario's name and its reward scheme.
    variables, actions
        Its state variables (with their level labels) and action names.
    steps, policy_version, mean_entropy, top3_share
        Its progress now (as in :class:`SessionStatus`).
    first
        The oldest step the history holds (1, or later once it has dropped old steps;
        ``steps + 1`` before the first step).
    records
        The steps asked for, in step order.
    """

    id: str
    scenario: str
    reward: str
    variables: tuple[VariableInfo, ...]
    actions: tuple[str, ...]
    steps: int
    policy_version: int
    mean_entropy: float
    top3_share: float | None
    first: int
    records: tuple[StepRecord, ...]
