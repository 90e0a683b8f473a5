"""What the service reports: the reply to a step, a session's status, its learned model.

Plain frozen data, so the HTTP adapter (and any other front end) serialises it without
reaching into a live session.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from apomdp.service.store import StudyLink


@dataclass(frozen=True)
class Explanation:
    """Why a decision's action won.

    Attributes
    ----------
    top
        The best actions at the belief and their values ``Q(b, a) = max_{k: a_k = a}
        alpha_k . b``, ``(action, value)`` best first (ties: the lower action first, as the
        policy breaks them).
    suggested
        The policy's action (the first of ``top``, unless an action rule such as epsilon-greedy
        chose another).
    override
        Whether an operator's action was taken instead of ``suggested``.
    value_impact
        The expected value impact of the action taken, ``sum_s' P(s'|s,a) V(s') - V(s)`` under
        the learned model (the SVR term).
    info_bonus
        What the reward scheme adds to it: ``R(s, a) - value_impact`` (ISVR's entropy term, a
        count bonus, R-MAX's optimism; 0 for SVR).
    actions
        The scenario's action names, in index order.
    """

    top: tuple[tuple[int, float], ...]
    suggested: int
    override: bool
    value_impact: float
    info_bonus: float
    actions: tuple[str, ...] = ()


@dataclass(frozen=True)
class StepResult:
    """The reply to one step: the one declaration of it.

    Its fields, in order, are the reply of every adapter: the HTTP ``StepResponse`` schema is
    generated from them (each field's ``metadata["wire"]`` is its description there, ``None``
    for none) and the JSON reply is written from them (:mod:`apomdp.http.payloads`); the HTTP
    client reads them back (:class:`~apomdp.client.api.StepReply`), and the ROS 1 and MCAP
    decision messages carry them with the observation (:func:`decision_fields
    <apomdp.frontends.ros1.decision_fields>`).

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
    complete
        Whether the session is complete after this step (a study session's length reached):
        further steps are refused.
    explanation
        Why the action won (``None`` only for results built by hand).
    """

    action: int = field(metadata={"wire": "action index"})
    action_name: str = field(metadata={"wire": None})
    step: int = field(metadata={"wire": "accepted steps so far, this one included"})
    policy_version: int = field(metadata={"wire": "version of the policy that chose the action"})
    reward: float = field(metadata={"wire": "model reward R(s, a) of the action, at acting time"})
    mean_entropy: float = field(metadata={"wire": "mean transition entropy H(T), at acting time"})
    complete: bool = field(
        default=False,
        metadata={"wire": "the session is complete after this step (its study length reached)"},
    )
    explanation: Explanation | None = field(default=None, metadata={"wire": "why the action won"})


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
class OperatorView:
    """A session's operator state and progress, as the console shows it.

    Attributes
    ----------
    paused
        Whether steps are refused until the operator resumes.
    pending_override
        The action the next step will answer instead of the policy's (``None``: none).
    excluded
        Why the session is excluded from analysis (``None``: included).
    finished
        Why the operator ended it early (``None``: not ended by hand).
    complete
        Whether it takes no more steps (length reached or finished).
    active_seconds
        Seconds from its first step to its last, pauses excluded.
    study
        Its study, participant, condition and position (``None``: in no study).
    max_steps, max_minutes
        The study's session length (``None``: no such limit).
    """

    paused: bool = False
    pending_override: int | None = None
    excluded: str | None = None
    finished: str | None = None
    complete: bool = False
    active_seconds: float = 0.0
    study: StudyLink | None = None
    max_steps: int | None = None
    max_minutes: float | None = None


@dataclass(frozen=True)
class SessionStatus:
    """What :meth:`SessionService.get` reports about a session.

    ``solve`` describes the solve of the acting policy (``solver``, ``stopped``, ``seconds``
    and the solver's own figures: SARSOP's root bounds, QMDP's MDP residual); ``population``
    the session's population and prior (``None``: it is in none). ``top3_share`` counts the
    steps in the 3 highest-ranked states (ties broken by state index, the paper's ``t_3``),
    ``top_value_share`` those whose value is at least the third-best value, ties included (with
    ``V = 10 * satisfaction`` every state of the best satisfaction). ``cumulative_reward`` is
    ``R_c``; ``plan_age`` the samples learned since the acting policy's model; ``explanation``
    the last decision's; ``operator`` the pause, override, exclusion and study state.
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
    top_value_share: float | None = None
    cumulative_reward: float = 0.0
    plan_age: int = 0
    explanation: Explanation | None = None
    operator: OperatorView = field(default_factory=OperatorView)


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
    override
        Whether an operator chose the action instead of the policy.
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
    override: bool = False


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
    top_value_share, cumulative_reward, plan_age, explanation, operator
        As in :class:`SessionStatus`.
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
    top_value_share: float | None = None
    cumulative_reward: float = 0.0
    plan_age: int = 0
    explanation: Explanation | None = None
    operator: OperatorView = field(default_factory=OperatorView)
