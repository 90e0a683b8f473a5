"""One user's live session: the agent, its lock, its step log and its background planner.

A robot reports the user's observed state (a tuple of 1-based levels) and gets the next action:

1. the transition ``(previous state, previous action, this state)`` is observed by the agent
   (learned, rewards refreshed);
2. every ``t_c`` integrated samples (:meth:`AlphaPOMDPAgent.replan_due`) the POMDP is re-solved:
   with ``replan="sync"`` before answering (exactly reproducible), with ``"background"`` on a
   worker thread, or in a worker process (:mod:`apomdp.service.plan_workers`), while the current
   policy keeps answering; the new policy is swapped in atomically
   (:meth:`~AlphaPOMDPAgent.install`) between two steps;
3. the action for this state is chosen, and the step is committed to the store *before* the
   reply. A step that fails (a solve, the commit) is undone with the agent's
   :meth:`~AlphaPOMDPAgent.checkpoint` / :meth:`~AlphaPOMDPAgent.restore`.

Background re-planning runs at most one solve per session at a time and coalesces: a re-plan
that becomes due while one is running is done once afterwards, from the newest snapshot.
Every installed plan is logged as "snapshot after step ``k``, installed after step ``j``", so
that :meth:`Session.replay` replays the step log through a fresh agent, re-plans at the same
snapshots and installs at the same points: a restored session has the same counts, the same
policy and gives the same next action. (With a SARSOP ``timeout`` a re-solve may stop at a
different point than the original did; the logged actions stay the truth, and differing
replayed actions are counted in ``replay_mismatches``.)

With worker processes a re-plan is a detached :class:`~apomdp.agent.agent.PlanTask` taken under
the lock right after the step that asked for it — or, once the session's worker has a mirror of
it, only the samples learned since (:mod:`apomdp.service.plan_mirror`), which stand for the same
task bit for bit: a strategy that draws when planning (psrl)
draws from a copy of the session's random streams, and the position the copy reached comes
back with the plan and is installed with it. Only re-plans draw in background mode (a strategy
drawing both when acting and when planning must be ``sync``), one at a time, in snapshot order,
so the streams advance exactly as :meth:`Session.replay` advances them (it re-plans in process,
at the logged snapshots); a re-plan that failed or was not installed leaves them untouched, as
the replay (which never sees it) does.

A session in a population (:mod:`apomdp.service.populations`) starts from the population prior
recorded at its creation (a :class:`~apomdp.priors.prior_counts.PriorCounts` or
:class:`~apomdp.priors.prior_counts.MixtureCounts` learner);
:func:`~apomdp.service.session_restore.restore_session` rebuilds that prior from the record
before replaying the steps.

The session's parts are mixins, one job each: the operator's actions
(:mod:`apomdp.service.operator`), background re-plans (:mod:`apomdp.service.session_plans`), the
replay of its logs (:mod:`apomdp.service.session_replay`) and its views
(:mod:`apomdp.service.session_views`); a stored session is rebuilt by
:func:`~apomdp.service.session_restore.restore_session`.

Every accepted step (and every replayed one) is also appended to the session's in-memory
:class:`~apomdp.service.history.StepHistory`, which :meth:`Session.history` reads (the
dashboard's data).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apomdp.agent.agent import AlphaPOMDPAgent
from apomdp.agent.setup import build_agent
from apomdp.config.session import SessionConfig
from apomdp.config.session_setup import SessionSetup
from apomdp.learning.counts import TransitionCounts
from apomdp.priors.population import PopulationPrior
from apomdp.problem.values import state_ranks, top_value_mask
from apomdp.rewards.state_value import StateValueReward
from apomdp.scenarios.draws import strategy_generator
from apomdp.service.errors import Conflict, LeaseLost, NotFound
from apomdp.service.events import OperatorState
from apomdp.service.history import StepHistory
from apomdp.service.operator import OperatorActions
from apomdp.service.plan_mirror import MirrorLink
from apomdp.service.plan_workers import PlanWorkers
from apomdp.service.populations import check_learner, prior_digest
from apomdp.service.session_plans import BackgroundPlanning
from apomdp.service.session_replay import SessionReplay
from apomdp.service.session_types import Decision, StudyBinding
from apomdp.service.session_views import SessionViews
from apomdp.service.step_keys import RequestKeys, repeated_result
from apomdp.service.store import (
    Membership,
    NewSession,
    StepDetail,
    Store,
)
from apomdp.service.views import (
    Explanation,
    StepResult,
)

FloatArray = NDArray[np.float64]

logger = logging.getLogger(__name__)


def _agent(setup: SessionSetup, prior: PopulationPrior | None) -> AlphaPOMDPAgent:
    """The session's agent, its learner starting from ``prior`` (``None``: the flat one)."""
    if prior is None:
        return setup.build_agent()
    rng = None
    if setup.draws.any:
        assert setup.seeds is not None
        rng = [strategy_generator(setup.seeds)]
    return build_agent(setup.agent, setup.scheme(), None, rng, prior=prior)


#: How many of the best actions a decision's explanation lists.
EXPLAINED_ACTIONS = 3


class Session(OperatorActions, BackgroundPlanning, SessionReplay, SessionViews):
    """One user's live model: agent, lock, step log and background planner.

    Built by :class:`SessionService`; every public method is thread-safe.

    ``membership`` is the session's population record (``None``: in no population) and
    ``prior`` the population prior its learner starts from (``None``: the flat prior).

    Background re-plans run on ``executor``'s threads; with ``workers`` those threads hand
    each solve to a worker process (:class:`~apomdp.service.plan_workers.PlanWorkers`) and
    wait for it without holding the GIL.
    """

    def __init__(
        self,
        session_id: str,
        config: SessionConfig,
        setup: SessionSetup,
        created: float,
        store: Store,
        executor: Executor,
        membership: Membership | None = None,
        prior: PopulationPrior | None = None,
        workers: PlanWorkers | None = None,
        study: StudyBinding | None = None,
        operator: OperatorState | None = None,
    ) -> None:
        self.id = session_id
        #: The session's place in a study (``None``: in none).
        self.study = study
        #: What operators did to it (annotations, pauses, overrides, exclusion).
        self.operator = operator if operator is not None else OperatorState()
        self.config = config
        self.setup = setup
        self.created = created
        self.scenario = setup.scenario
        self._store = store
        self._executor = executor
        self._workers = workers if config.background else None
        if self._workers is not None:
            try:
                self._workers.start()  # ready by the first re-plan
            except OSError:  # retried on first use (and logged if it fails then)
                logger.exception("session %s: planner processes not started", session_id)
        values, weights = setup.tables.arrays()
        if membership is not None:
            check_learner(membership.kind, setup.agent.learning)
        self.membership = membership
        self.prior = prior
        self._prior_digest = prior_digest(prior)
        self._top = state_ranks(values.sum(axis=0)[None, :])[0] < 3
        self._top_valued = top_value_mask(values.sum(axis=0)[None, :])[0]
        with np.errstate(all="ignore"):
            self._true_value = weights @ values  # V_w(s) per flat state
        self._lock = threading.Condition(threading.Lock())
        self._planning = False
        self._solve_seconds: float | None = None  # running mean of the CPU per re-plan
        #: Bumped when the model is rebuilt (an undo): a re-plan started before is dropped.
        self._epoch = 0
        self.closed = False
        #: Whether another replica serves it now (it was closed here to hand it over).
        self.moved = False
        self._plan_kept = 0  # (the number of the last plan stored: see keep_plan)
        self._plan_kept_at = -float("inf")
        #: Seconds a step waits for a background re-plan still running (see :meth:`step`).
        self.plan_wait = 0.0
        self._step_ended = -float("inf")  # (monotonic: see stepping_fast)
        self._plan_waiters: list[Callable[[], None]] = []  # (see when_planned)
        self._fresh()

    def _fresh(self) -> None:
        """(lock held, or in the constructor) A new agent and empty logs: the session before
        its first step."""
        self.agent = _agent(self.setup, self.prior)
        # In background mode a step draws only for an action rule; a sampled planning model
        # is drawn on the planner thread (or in a worker process, from a copy of the streams
        # whose advanced position comes back with the plan), and a rollback must not rewind
        # that stream.
        self._step_draws = self.agent.rng is not None and (
            not self.config.background or self.agent.action_rule is not None
        )
        self._history = StepHistory()
        self._keys = RequestKeys()  # (the request keys of its last keyed steps; step_keys)
        self.steps = 0
        self._top3 = 0
        self._top_value_steps = 0
        self._reward_sum = 0.0
        self._first_at: float | None = None
        self._last_at: float | None = None
        self._last_state: int | None = None
        self._last_action: int | None = None
        self._last_explanation: Explanation | None = None
        self._plan_samples = 0  # the samples the acting policy was solved on
        self._last_due = 0
        self._last_snapshot = 0
        self._plans = 0
        self._dirty = False
        #: What this session's worker process keeps of it (re-plans shipped as deltas).
        self.mirror = MirrorLink(self.id) if self._workers is not None else None
        self.replay_mismatches = 0

    @property
    def background(self) -> bool:
        """Whether re-plans run in the background."""
        return self.config.background

    # ------------------------------------------------------------------- core
    def _advance(self, state: int, override: int | None = None) -> Decision:
        """Learn the pending transition into ``state``, re-plan (sync), choose the action
        (``override``'s, if given, instead of the policy's) and explain it."""
        due = False
        if self._last_action is None:
            self.agent.start(state)
        else:
            replanned = self.agent.observe(self._last_action, state, replan=not self.background)
            due = self.agent.replan_due()
            if replanned:
                self._plan_samples = int(self.agent.steps)
        suggested, values = self.agent.act_explained()
        action = suggested if override is None else override
        reward = float(self.agent.reward_of(action))
        entropy = float(self.agent.counts.mean_entropy())
        q = values.tolist()
        order = sorted(range(len(q)), key=lambda a: -q[a])[:EXPLAINED_ACTIONS]  # stable: ties
        top = tuple((a, q[a]) for a in order if math.isfinite(q[a]))
        impact = self._impact(state, action, reward)
        names = self.scenario.actions.names
        why = Explanation(top, suggested, override is not None, impact, reward - impact, names)
        return Decision(action, reward, entropy, due, why)

    def _impact(self, state: int, action: int, reward: float) -> float:
        """(lock held) The expected value impact ``sum_s' P(s'|s,a) V(s') - V(s)`` of
        ``action`` at ``state`` under the learned model (``reward``: its ``R(s, a)``)."""
        agent = self.agent
        scheme = agent.reward
        if isinstance(scheme, StateValueReward) and agent.model is agent.counts:
            # SVR, ISVR, MSVR on the learned model: R = impact + info_weight * H, H cached
            if not scheme.info_weight:
                return reward
            counts = agent.counts
            if isinstance(counts, TransitionCounts):
                h = float(counts.row_entropy(state)[action])
            else:
                h = float(counts.entropy()[state, action])
            return reward - scheme.info_weight * h
        v = self._true_value
        with np.errstate(all="ignore"):
            return float(agent.counts.expectation(v)[state, action] - v[state])

    def _commit(self, state: int, d: Decision, at: float) -> None:
        self.steps += 1
        if self._first_at is None:
            self._first_at = at
        self._last_at = at
        self._last_state = state
        self._last_action = d.action
        self._last_explanation = d.explanation
        self._top3 += int(self._top[state])
        self._top_value_steps += int(self._top_valued[state])
        self._reward_sum += d.reward
        if d.due:
            self._last_due = self.steps

    def _check_open(self) -> None:
        if self.moved:
            raise LeaseLost(self.id)
        if self.closed:
            raise NotFound("session", f"no session {self.id!r}")

    def _last_step(self) -> tuple[tuple[int, ...], str] | None:
        """(lock held) The last step's state (levels) and action name (``None``: no step)."""
        if self._last_state is None or self._last_action is None:
            return None
        state = self.scenario.space.state(self._last_state)
        return state, self.scenario.actions.name(self._last_action)

    @property
    def complete(self) -> bool:
        """Whether the session takes no more steps: its study length is reached, or an
        operator finished it."""
        return self.operator.finished is not None or self._length_reached(self.steps, self._last_at)

    def _length_reached(self, steps: int, last_at: float | None) -> bool:
        """Whether a study session of ``steps`` steps, the last at ``last_at``, has its length."""
        if self.study is None:
            return False
        first = self._first_at if self._first_at is not None else last_at
        return self.study.length.reached(steps, self.operator.active_seconds(first, last_at))

    def active_seconds(self) -> float:
        """Seconds from the first step to the last, pauses excluded (0 before two steps)."""
        return self.operator.active_seconds(self._first_at, self._last_at)

    def _check_accepting(self) -> None:
        """(lock held) Refuse a step of a paused or complete session, or one its study holds
        back."""
        if self.operator.paused:
            raise Conflict("session", f"{self.id} is paused by the operator; retry after resume")
        if self.complete:
            why = self.operator.finished
            if why is None and self.study is not None:
                why = f"its length ({self.study.length.describe()}) is reached"
            raise Conflict("session", f"{self.id} is complete after {self.steps} steps: {why}")
        if self.study is not None:
            self.study.gate()

    def step(
        self,
        observation: Sequence[int | str] | Mapping[str, int | str],
        key: str | None = None,
        wait: bool = True,
    ) -> StepResult:
        """Accept the user's observed state and return the next action.

        The state is 1-based levels, in the scenario's variable order or by variable name
        (see :meth:`StateSpace.validate_state <apomdp.problem.spaces.StateSpace.validate_state>`).
        A step carrying the request ``key`` of an earlier step is answered with that step's
        reply and not learned again (:mod:`apomdp.service.step_keys`). A step right after the
        previous one waits for the re-plan that one asked for (:meth:`_await_plan`) unless
        ``wait`` is false (its caller waited already, e.g. on an event loop).

        Raises
        ------
        ValidationError
            For a malformed observation (nothing is learned or recorded then), or a ``key``
            used for another observation.
        NotFound
            If the session was deleted meanwhile.
        StoreError
            If the step could not be committed (the model is rolled back, as after any
            failure during the step).
        """
        started = time.perf_counter()
        space = self.scenario.space
        state = space.index(observation, "observation")
        with self._lock:
            self._check_open()
            if key is not None:
                again = self._answer_again(key, state)
                if again is not None:  # a retry: answered again, before any other check
                    return again
            if wait and self.stepping_fast:
                self._await_plan()
                self._check_open()
            self._check_accepting()
            cp = self.agent.checkpoint(streams=self._step_draws)
            plan_samples = self._plan_samples
            try:
                d = self._advance(state, self.operator.pending_override(self.steps))
                at = time.time()
                why = d.explanation
                detail = StepDetail(
                    d.reward, why.value_impact, why.info_bonus, d.entropy,
                    self.agent.policy_version, time.perf_counter() - started, why.suggested,
                    why.override, why.top,
                )  # fmt: skip
                complete = self._length_reached(self.steps + 1, at)  # (:attr:`complete` after it)
                self._store.append_step(
                    self.id, self.steps + 1, state, d.action, at, detail, key, complete
                )
            except BaseException:  # a failed solve or commit leaves no trace in the model
                self.agent.restore(cp)
                self._plan_samples = plan_samples
                raise
            self._commit(state, d, at)
            if key is not None:
                self._keys.remember(key, self.steps)
            if self.mirror is not None and self.steps > 1:  # the step learned a sample
                assert self.agent.last_samples is not None
                self.mirror.learned(self.agent.last_samples)
            version = self.agent.policy_version
            self._history.append(
                at, state, d.action, d.reward, d.entropy, version, d.explanation.override
            )
            if d.due and self.background:
                self._request_plan()
            self._step_ended = time.monotonic()
            return self._result(d, version)

    def _await_plan(self) -> None:
        """(lock held) Wait at most :attr:`plan_wait` seconds for the background re-plan that
        is running to be installed, so that a step that comes right after the one that asked
        for it acts on it, as in the offline loop (a robot stepping every 100 ms never waits;
        a conductor or a replay stepping back to back would otherwise act on a policy one or
        two samples old, and learn worse). The lock is free meanwhile: the re-plan installs
        under it, logged after the previous step, as a replay installs it."""
        plans = self._plans
        self._lock.wait_for(
            lambda: self._plans != plans or not self._planning or self.closed, self.plan_wait
        )

    @property
    def stepping_fast(self) -> bool:
        """Whether a step now would wait for a re-plan (:meth:`_await_plan`): one is running,
        and the previous step ended less than :attr:`plan_wait` ago (a client stepping back to
        back; a robot stepping every 100 ms never waits)."""
        return (
            self._planning
            and self.plan_wait > 0
            and time.monotonic() - self._step_ended < self.plan_wait
        )

    def _answer_again(self, key: str, state: int) -> StepResult | None:
        """(lock held) The first reply of the stored step that carried ``key`` (``None``: no
        step of this session holds it, or no longer: the step is new)."""
        step = self._keys.step_of(key)
        if step is None:
            return None
        row = self._store.step_row(self.id, step)
        if row is None or row.key != key:  # (an undone step: its key went with it)
            return None
        return repeated_result(row, state, key, self.scenario.actions.names)

    def _result(self, d: Decision, version: int) -> StepResult:
        """(lock held) The reply to the step just committed."""
        return StepResult(
            d.action,
            self.scenario.actions.name(d.action),
            self.steps,
            version,
            d.reward,
            d.entropy,
            self.complete,
            d.explanation,
        )


@dataclass(frozen=True)
class NewLiveSession:
    """A session built but not yet recorded or served: the live object and its store row (see
    :meth:`SessionService.prepare <apomdp.service.sessions.SessionService.prepare>`)."""

    session: Session
    row: NewSession
