"""The rows of a session database as Python values: a step and its figures, a plan, an
operator's event, a population membership, a session's place in a study, a stored session.

They are what :class:`~apomdp.service.store.Store` writes and reads back; frozen (a named
tuple for :class:`StepDetail`, made every step).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple


class StepDetail(NamedTuple):
    """A step's figures as it answered them (schema 3; a named tuple: one is made every step).

    Attributes
    ----------
    reward
        The model reward ``R(s, a)`` of the action taken, at acting time.
    impact, bonus
        Its parts: the expected value impact ``sum_s' P(s'|s,a) V(s') - V(s)`` under the learned
        model, and what the reward adds to it (ISVR's entropy term, a count bonus, ...).
    entropy
        The mean transition entropy ``H(T)`` at acting time.
    version
        The version of the policy that chose the action.
    latency
        Seconds the decision took (learning, re-planning when due and choosing; not the
        commit).
    suggested
        The policy's own action (the action taken unless ``override``).
    override
        Whether an operator chose the action taken instead.
    top
        The best actions at the belief, ``(action, value)`` best first (the explanation).
    """

    reward: float
    impact: float
    bonus: float
    entropy: float
    version: int
    latency: float
    suggested: int
    override: bool = False
    top: tuple[tuple[int, float], ...] = ()

    def columns(self) -> tuple[Any, ...]:
        """The values of :data:`~apomdp.service.store_schema.STEP_DETAIL_COLUMNS`, in order."""
        top = str([list(t) for t in self.top])  # ints and finite floats: valid JSON
        return (self.reward, self.impact, self.bonus, self.entropy, self.version, self.latency,
                self.suggested, int(self.override), top)  # fmt: skip


def detail_from_columns(row: Sequence[Any]) -> StepDetail | None:
    """A :class:`StepDetail` from its columns (``None``: a step stored before schema 3)."""
    if row[0] is None:
        return None
    top = tuple((int(a), float(v)) for a, v in json.loads(row[8] or "[]"))
    return StepDetail(
        float(row[0]), float(row[1]), float(row[2]), float(row[3]), int(row[4]), float(row[5]),
        int(row[6]), bool(row[7]), top,
    )  # fmt: skip


@dataclass(frozen=True)
class StepRow:
    """One accepted step: observed flat ``state``, the ``action`` taken, wall time ``at``,
    (schema 3) the figures it answered with, and (schema 4) the client's request ``key`` and
    whether the reply said the session was ``complete``."""

    step: int
    state: int
    action: int
    at: float
    detail: StepDetail | None = None
    key: str | None = None
    complete: bool = False


def step_row(row: Sequence[Any]) -> StepRow:
    """A :class:`StepRow` from the columns of
    :data:`~apomdp.service.store_schema.STEP_SELECT`."""
    n = len(row)
    return StepRow(
        int(row[0]), int(row[1]), int(row[2]), float(row[3]), detail_from_columns(row[4 : n - 2]),
        None if row[n - 2] is None else str(row[n - 2]), bool(row[n - 1]),
    )  # fmt: skip


@dataclass(frozen=True)
class EventRow:
    """Something an operator did to a session, in order (``seq``), at wall time ``at``, after
    step ``step``: its ``kind`` (see :mod:`apomdp.service.events`) and its details."""

    seq: int
    at: float
    step: int
    kind: str
    detail: dict[str, Any]


@dataclass(frozen=True)
class StudyLink:
    """A session's place in a user study: the participant's ``position``-th session (1-based),
    run under ``condition``."""

    study: str
    participant: str
    condition: str
    position: int


@dataclass(frozen=True)
class PlanRow:
    """An installed background plan: snapshot taken after step ``snapshot``, installed after
    step ``installed`` (``snapshot <= installed``); ``seq`` orders the plans of a session."""

    seq: int
    snapshot: int
    installed: int


@dataclass(frozen=True)
class Membership:
    """A session's population and the prior it starts from.

    Attributes
    ----------
    population
        The population's name.
    kind
        The prior the session uses: ``none`` (it only joined), ``pooled`` or ``mixture``.
    n_states, n_actions
        The shape of the session's model (every session of a population has the same).
    seed
        Root seed of the prior fit's stream (``None``: nothing was fitted).
    prior
        The fitted prior as plain data (``None``: the flat prior, e.g. the population's first
        session, or kind ``none``).
    members
        ``(session id, steps)`` of the sessions the prior was fit from, in fit order: each
        one's first ``steps`` steps (the members may have gone on, or been deleted, since).
    """

    population: str
    kind: str
    n_states: int
    n_actions: int
    seed: int | None = None
    prior: dict[str, Any] | None = None
    members: tuple[tuple[str, int], ...] = ()


@dataclass(frozen=True)
class MemberSteps:
    """A population's session as the store holds it: its id and its steps' states and
    actions, in step order."""

    id: str
    states: tuple[int, ...]
    actions: tuple[int, ...]


@dataclass(frozen=True)
class StoredSession:
    """Everything stored about one session, steps and plans in order (and its population)."""

    id: str
    config: dict[str, Any]
    values: dict[str, Any]
    created: float
    steps: tuple[StepRow, ...]
    plans: tuple[PlanRow, ...]
    membership: Membership | None = None
    events: tuple[EventRow, ...] = ()
    study: StudyLink | None = None
    #: Its last installed plan as stored (``(seq, bytes)``; ``None``: none stored).
    last_plan: tuple[int, bytes] | None = None


@dataclass(frozen=True)
class NewSession:
    """A session to record: its id, configuration, value functions, creation time, population
    membership and place in a study (see :meth:`Store.create_sessions`)."""

    id: str
    config: dict[str, Any]
    values: dict[str, Any]
    created: float
    membership: Membership | None = None
    study: StudyLink | None = None
