"""Rebuilding a stored session: its configuration resolved again, its population prior rebuilt
from the record, its operator events and its logs replayed (see
:meth:`Session.replay <apomdp.service.session.Session.replay>`).
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Executor

from apomdp.config.session import SessionConfig
from apomdp.config.session_setup import resolve
from apomdp.problem.values import ValueTables
from apomdp.service.events import OperatorState
from apomdp.service.plan_workers import PlanWorkers
from apomdp.service.populations import layout_of, restored_prior
from apomdp.service.session import Session
from apomdp.service.session_replay import ReplayedStep
from apomdp.service.session_types import StudyBinding
from apomdp.service.store import Store, StoredSession, StoreError

#: Largest scenario a stored session is rebuilt with: it was accepted when it was created, so
#: it is restored whatever the service's present limits.
RESTORE_MAX_STATES = 10_000_000


def restore_session(
    stored: StoredSession,
    store: Store,
    executor: Executor,
    on_step: Callable[[ReplayedStep], None] | None = None,
    max_states: int = RESTORE_MAX_STATES,
    workers: PlanWorkers | None = None,
    study: StudyBinding | None = None,
    time_limit: float | None = None,
) -> Session:
    """A stored session rebuilt: a fresh session replaying its logs (see :meth:`Session.replay`),
    its learner starting from the population prior it recorded (if any).

    Parameters
    ----------
    stored
        The session as :meth:`Store.load` returned it.
    store, executor, workers
        Where the rebuilt session commits and re-plans (see :class:`Session`).
    on_step
        Passed to :meth:`Session.replay`.
    max_states
        Largest scenario rebuilt (default :data:`RESTORE_MAX_STATES`).
    study
        Its place in a study (the caller resolves ``stored.study``; ``None``: none).
    time_limit
        Stop each of its solves after this many seconds (``None``: never; no estimate refuses
        a stored session).

    Raises
    ------
    ApomdpError
        If its configuration is refused by this version, or its logs are inconsistent.
    """
    config = SessionConfig.from_mapping(stored.config)
    tables = ValueTables.from_json(stored.values)
    setup = resolve(config, tables, max_states=max_states, max_bytes=None, time_limit=time_limit)
    membership = stored.membership
    if (membership is None) != (config.population is None) or (
        membership is not None and membership.population != config.population
    ):
        raise StoreError(f"db: session {stored.id} has a population record unlike its config")
    sc = setup.scenario
    prior = restored_prior(membership, layout_of(setup.agent.learning, sc.space, sc.n_actions))
    try:
        operator = OperatorState.replay(stored.events)
    except (KeyError, TypeError, ValueError) as e:
        raise StoreError(f"db: session {stored.id} has a corrupt event: {e}") from None
    session = Session(
        stored.id, config, setup, stored.created, store, executor, membership, prior, workers,
        study, operator,
    )  # fmt: skip
    session.replay(stored.steps, stored.plans, on_step, stored.last_plan)
    return session
