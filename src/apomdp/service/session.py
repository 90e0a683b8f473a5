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
:class:`~apomdp.priors.prior_counts.MixtureCounts` learner); :func:`restore_session` rebuilds
that prior from the record before replaying the steps.

Every accepted step (and every replayed one) is also appended to the session's in-memory
:class:`~apomdp.service.history.StepHistory`, which :meth:`Session.history` reads (the
dashboard's data).
"""

from __future__ import annotations

import hashlib
import itertools
import logging
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from apomdp.agent.agent import AlphaPOMDPAgent, PlanResult, PlanTask
from apomdp.agent.setup import build_agent
from apomdp.config.session import SessionConfig
from apomdp.config.session_setup import SessionSetup, resolve
from apomdp.learning.counts import TransitionCounts
from apomdp.learning.factored import FactoredCounts
from apomdp.learning.learners import TransitionLearner
from apomdp.learning.streams import StreamState
from apomdp.priors.population import PopulationPrior
from apomdp.priors.prior_counts import MixtureCounts
from apomdp.problem.values import ValueTables, state_ranks, top_value_mask
from apomdp.rewards.state_value import StateValueReward
from apomdp.scenarios.draws import strategy_generator
from apomdp.service.errors import Conflict, NotFound
from apomdp.service.events import OperatorState
from apomdp.service.history import HISTORY_PAGE, StepHistory
from apomdp.service.operator import OperatorActions
from apomdp.service.plan_mirror import KeyedTask, MirrorLink, PlanDelta
from apomdp.service.plan_workers import SHIP_SMOOTHING, PlanWorkers, PlanWorkersClosed, solved
from apomdp.service.populations import check_learner, layout_of, prior_digest, restored_prior
from apomdp.service.store import (
    Membership,
    NewSession,
    PlanRow,
    StepDetail,
    StepRow,
    Store,
    StoredSession,
    StoreError,
    StudyLink,
)
from apomdp.service.views import (
    Explanation,
    FactorTable,
    ModelSnapshot,
    OperatorView,
    SessionHistory,
    SessionPopulation,
    SessionStatus,
    StepRecord,
    StepResult,
    VariableInfo,
)
from apomdp.studies.length import SessionLength

FloatArray = NDArray[np.float64]

#: A background re-plan: a snapshot solved on the planner thread, a detached task solved
#: there, or a session's re-plan for its worker process (:mod:`apomdp.service.plan_mirror`).
PlanJob = tuple[TransitionLearner, FloatArray, PlanResult] | PlanTask | KeyedTask | PlanDelta

logger = logging.getLogger(__name__)


def _count(x: float) -> int | float:
    return int(x) if float(x).is_integer() else float(x)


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


@dataclass(frozen=True)
class StudyBinding:
    """A session's place in a user study, as the live session needs it.

    Attributes
    ----------
    link
        Study, participant, condition and position.
    length
        When the session is complete.
    gate
        Raises :class:`~apomdp.service.errors.Conflict` when the session may not step now (its
        study is closed, or an earlier session of the participant is not complete).
    """

    link: StudyLink
    length: SessionLength
    gate: Callable[[], None]


class Decision(NamedTuple):
    """What :meth:`Session._advance` decided for one step (a named tuple: made every step)."""

    action: int
    reward: float
    entropy: float
    due: bool
    explanation: Explanation


@dataclass(frozen=True, eq=False)
class ReplayedStep:
    """One step as :meth:`Session.replay` re-ran it: what its ``on_step`` callback receives.

    Attributes
    ----------
    row
        The logged step (flat state, the action taken, wall time).
    result
        What the step answered: the logged action (the truth), with the reward ``R(s, a)`` of
        that action, the mean entropy ``H(T)`` and the policy version at acting time, all
        recomputed by the replay (the values the live step reported).
    """

    row: StepRow
    result: StepResult
    _session: Session

    @property
    def observation(self) -> tuple[int, ...]:
        """The logged state as 1-based levels, in the scenario's variable order."""
        return self._session.scenario.space.state(self.row.state)

    def model(self) -> ModelSnapshot:
        """The learned model at this step's acting time.

        Valid only while the callback runs (the replay goes on afterwards).
        """
        return self._session._model_snapshot()


class Session(OperatorActions):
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
        if self.operator.finished is not None:
            return True
        return self.study is not None and self.study.length.reached(
            self.steps, self.active_seconds()
        )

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

    def step(self, observation: Sequence[int | str] | Mapping[str, int | str]) -> StepResult:
        """Accept the user's observed state and return the next action.

        The state is 1-based levels, in the scenario's variable order or by variable name
        (see :meth:`StateSpace.validate_state <apomdp.problem.spaces.StateSpace.validate_state>`).

        Raises
        ------
        ValidationError
            For a malformed observation (nothing is learned or recorded then).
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
                self._store.append_step(self.id, self.steps + 1, state, d.action, at, detail)
            except BaseException:  # a failed solve or commit leaves no trace in the model
                self.agent.restore(cp)
                self._plan_samples = plan_samples
                raise
            self._commit(state, d, at)
            if self.mirror is not None and self.steps > 1:  # the step learned a sample
                assert self.agent.last_samples is not None
                self.mirror.learned(self.agent.last_samples)
            version = self.agent.policy_version
            self._history.append(
                at, state, d.action, d.reward, d.entropy, version, d.explanation.override
            )
            if d.due and self.background:
                self._request_plan()
            return self._result(d, version)

    def _result(self, d: Decision, version: int) -> StepResult:
        """(lock held) The reply to the step just committed."""
        return StepResult(
            d.action,
            self.scenario.actions.name(d.action),
            self.steps,
            version,
            d.reward,
            d.entropy,
            d.explanation,
            self.complete,
        )

    # ------------------------------------------------------- background plans
    def _request_plan(self) -> None:
        """(lock held) Start a re-plan now, or once more after the running one."""
        if self._planning:
            self._dirty = True
        else:
            self._start_plan()

    def _start_plan(self) -> None:
        """(lock held) Snapshot after the current step and solve it on the executor.

        With worker processes the snapshot is detached (its own copy of the random streams
        and of the belief) here, under the lock, so it is exactly the state after this step.
        """
        job: PlanJob
        if self._workers is None:
            job = self.agent.snapshot()
        elif self.mirror is not None and self._workers.worth_shipping(self._solve_seconds):
            job = self.mirror.job(self.agent)
        else:
            job = self.agent.plan_task(self.agent.snapshot(), detach=True)
        self._planning = True
        self._dirty = False
        try:
            self._executor.submit(self._plan_job, job, self.steps, self._epoch)
        except RuntimeError:  # the executor is shutting down
            self._planning = False
            self._lock.notify_all()

    def _solve(
        self, job: PlanJob, snapshot_step: int
    ) -> tuple[PlanResult, StreamState | None, int]:
        """(planner thread) Solve a job of :meth:`_start_plan`: a re-plan in this session's
        worker process (then with the position its random streams advanced to), a detached
        task here if that is cheaper than shipping it, or a snapshot here, from the agent's
        own streams. Returns the plan, the streams' position and the snapshot's step (later
        than ``snapshot_step`` if the worker had lost the session's mirror: the snapshot is
        then taken again, in full)."""
        if isinstance(job, tuple):
            return self.agent.plan_from(job), None, snapshot_step
        workers = self._workers
        assert workers is not None
        if isinstance(job, PlanTask):
            reply = workers.solve_here(job)
        else:
            reply = workers.solve(job)
            if reply.lost:
                assert self.mirror is not None
                with self._lock:
                    job = self.mirror.job(self.agent, full=True)
                    snapshot_step = self.steps
                reply = workers.solve(job)
        # one re-plan at a time per session: only this thread touches the running mean
        if self._solve_seconds is None:
            self._solve_seconds = reply.seconds
        else:
            self._solve_seconds += SHIP_SMOOTHING * (reply.seconds - self._solve_seconds)
        result, streams = solved(reply)
        return result, streams, snapshot_step

    def _plan_job(self, job: PlanJob, snapshot_step: int, epoch: int) -> None:
        try:
            result, streams, snapshot_step = self._solve(job, snapshot_step)
        except Exception as e:
            if not isinstance(e, PlanWorkersClosed):  # (else the service is shutting down)
                logger.exception("session %s: background re-plan failed", self.id)
            with self._lock:
                self._not_installed()
                self._lock.notify_all()
            return
        with self._lock:
            try:
                if self.closed or epoch != self._epoch:  # ended, or rebuilt by an undo
                    self._not_installed()
                    if self._dirty and not self.closed:
                        self._start_plan()
                    return
                seq = self._plans + 1
                try:
                    self._store.log_plan(self.id, seq, snapshot_step, self.steps)
                except StoreError:
                    logger.exception("session %s: plan not installed", self.id)
                    self._not_installed()
                    return
                self.agent.install(result)
                if self.mirror is not None:
                    self.mirror.installed(result)
                if streams is not None and self.agent.rng is not None and not self._step_draws:
                    # the draws the solve made (from a copy: only re-plans draw then)
                    self.agent.rng.set_state(streams)
                self._plans = seq
                self._last_snapshot = snapshot_step
                self._plan_samples = max(0, snapshot_step - 1)
                if self._dirty:
                    self._start_plan()
                else:
                    self._planning = False
            finally:
                self._lock.notify_all()

    def _not_installed(self) -> None:
        """(lock held) A re-plan ended without a plan to install."""
        self._planning = False
        if self.mirror is not None:
            self.mirror.lost()

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Wait until no background re-plan is running or pending; whether it is idle."""
        with self._lock:
            return self._lock.wait_for(lambda: not self._planning, timeout)

    # ----------------------------------------------------------------- replay
    def replay(
        self,
        steps: Sequence[StepRow],
        plans: Sequence[PlanRow],
        on_step: Callable[[ReplayedStep], None] | None = None,
    ) -> None:
        """Rebuild the state from the step log (and plan log) of a fresh session.

        The logged actions are the truth for the transitions; a recomputed action that
        differs from the logged one is counted in :attr:`replay_mismatches` (and logged).

        Parameters
        ----------
        steps, plans
            The session's logs, in order (as :meth:`Store.load` returns them).
        on_step
            Optional callback, called (under the session's lock: it must not call the
            session's public methods) after each replayed step, before the plans installed
            after that step, with a :class:`ReplayedStep`.

        Every replayed step is appended to the history (:meth:`history`) as the live step
        was: the logged action and wall time, its reward, the entropy and the policy version
        at acting time.

        Raises
        ------
        StoreError
            If the logs are inconsistent.
        """
        with self._lock:
            self._replay(steps, plans, on_step)

    def _replay(
        self,
        steps: Sequence[StepRow],
        plans: Sequence[PlanRow],
        on_step: Callable[[ReplayedStep], None] | None = None,
    ) -> None:
        """(lock held) :meth:`replay`'s work."""
        events: list[tuple[int, bool]] = []  # (after step, is_install), in the true order
        for p in plans:
            events.append((p.snapshot, False))
            events.append((p.installed, True))
        if plans and not self.background:
            raise StoreError(f"db: session {self.id} is sync but has background plans logged")
        if any(b[0] < a[0] for a, b in itertools.pairwise(events)):
            raise StoreError(f"db: session {self.id} has plans logged out of order")
        n = self.scenario.n_states
        pending: PlanResult | None = None
        ei = 0
        for k, row in enumerate(steps, start=1):
            if row.step != k or not 0 <= row.state < n:
                raise StoreError(f"db: session {self.id} has a corrupt step {row.step}")
            if not 0 <= row.action < self.scenario.n_actions:
                raise StoreError(f"db: session {self.id} has a corrupt step {row.step}")
            overridden = row.detail is not None and row.detail.override
            d = self._advance(row.state, row.action if overridden else None)
            logged = row.detail.suggested if row.detail is not None else row.action
            if d.explanation.suggested != logged:
                self.replay_mismatches += 1
            if d.action != row.action:  # the logged action is the truth
                d = self._taken(d, row.state, row.action)
            self._commit(row.state, d, row.at)
            result = self._result(d, self.agent.policy_version)
            self._history.append(
                row.at, row.state, row.action, d.reward, d.entropy, result.policy_version,
                overridden,
            )  # fmt: skip
            if on_step is not None:
                on_step(ReplayedStep(row, result, self))
            while ei < len(events) and events[ei][0] == k:
                if events[ei][1]:
                    assert pending is not None
                    self.agent.install(pending)
                    self._plans += 1
                    self._plan_samples = max(0, self._last_snapshot - 1)
                    pending = None
                else:
                    pending = self.agent.plan_from(self.agent.snapshot())
                    self._last_snapshot = k
                ei += 1
        if ei < len(events):
            raise StoreError(f"db: session {self.id} has plans logged after its last step")
        if self.replay_mismatches:
            logger.warning(
                "session %s: %d replayed actions differ from the log",
                self.id,
                self.replay_mismatches,
            )
        if self.background and self._last_due > self._last_snapshot:
            self._request_plan()  # a due re-plan was lost with the previous process (or undone)

    def _taken(self, d: Decision, state: int, action: int) -> Decision:
        """(lock held) ``d`` with the logged ``action`` (a replayed re-solve that stopped
        elsewhere chose another): its reward and explanation."""
        reward = float(self.agent.reward_of(action))
        impact = self._impact(state, action, reward)
        why = d.explanation
        return Decision(
            action, reward, d.entropy, d.due,
            Explanation(
                why.top, why.suggested, why.override, impact, reward - impact, why.actions
            ),
        )  # fmt: skip

    # ------------------------------------------------------------ inspection
    def status(self) -> SessionStatus:
        """A consistent report (taken under the lock)."""
        with self._lock:
            self._check_open()
            pol = self.agent.policy
            digest = hashlib.sha256(pol.alphas.tobytes() + pol.actions.tobytes()).hexdigest()
            sc = self.scenario
            return SessionStatus(
                id=self.id,
                created=self.created,
                config=self.config.to_json(),
                scenario=sc.name,
                variables=dict(zip(sc.space.variables, sc.space.levels, strict=True)),
                actions=sc.actions.names,
                n_states=sc.n_states,
                steps=self.steps,
                samples=int(self.agent.steps),
                mean_entropy=float(self.agent.counts.mean_entropy()),
                top3_share=self._top3 / self.steps if self.steps else None,
                policy_version=self.agent.policy_version,
                policy_digest=digest[:16],
                replanning=self._planning,
                last_observation=(
                    None if self._last_state is None else sc.space.state(self._last_state)
                ),
                last_action=self._last_action,
                replay_mismatches=self.replay_mismatches,
                values=self.setup.tables.to_json(),
                reward=self.config.reward,
                reward_params=self.setup.reward_params(),
                learning=self.setup.learning_options(),
                solve=self.agent.plan_result.info(),
                population=self._population(),
                top_value_share=self._top_value_steps / self.steps if self.steps else None,
                cumulative_reward=self._reward_sum,
                plan_age=int(self.agent.steps) - self._plan_samples,
                explanation=self._last_explanation,
                operator=self._operator_view(),
            )

    def _operator_view(self) -> OperatorView:
        """(lock held) The operator state and progress."""
        op = self.operator
        b = self.study
        return OperatorView(
            paused=op.paused,
            pending_override=op.pending_override(self.steps),
            excluded=op.excluded,
            finished=op.finished,
            complete=self.complete,
            active_seconds=self.active_seconds(),
            study=None if b is None else b.link,
            max_steps=None if b is None else b.length.steps,
            max_minutes=None if b is None else b.length.minutes,
        )

    def _population(self) -> SessionPopulation | None:
        """(lock held) The session's population and prior, for its status."""
        m = self.membership
        if m is None:
            return None
        c = self.agent.counts
        posterior = None
        if isinstance(c, MixtureCounts):
            posterior = tuple(float(x) for x in c.type_posterior())
        return SessionPopulation(
            name=m.population,
            kind=m.kind,
            members=len(m.members),
            member_steps=sum(n for _, n in m.members),
            prior=None if self.prior is None else self.prior.describe(),
            type_posterior=posterior,
            digest=self._prior_digest,
        )

    def history(self, since: int = 0, limit: int = HISTORY_PAGE) -> SessionHistory:
        """The session's figures now and its steps after step ``since``.

        Parameters
        ----------
        since
            Return the steps numbered above it (0: from the first held).
        limit
            Most steps returned (the oldest first); ask again from the last one for more.

        Notes
        -----
        Only the copy of the asked-for steps is taken under the lock; the records are built
        outside it, so a reader holds a step up by microseconds.
        """
        with self._lock:
            self._check_open()
            part = self._history.since(since, limit)
            first = self._history.first
            steps = self.steps
            version = self.agent.policy_version
            top3 = self._top3
            top_value = self._top_value_steps
            reward_sum = self._reward_sum
            plan_age = int(self.agent.steps) - self._plan_samples
            explanation = self._last_explanation
            operator = self._operator_view()
            entropy = self._history.last_entropy
            if entropy is None:
                entropy = float(self.agent.counts.mean_entropy())
        sc = self.scenario
        space = sc.space
        names = sc.actions.names
        flat = np.frombuffer(part.state, dtype=np.int64)
        levels: list[list[int]] = space.levels_of(flat).tolist()
        values: list[float] = self._true_value[flat].tolist()
        records = tuple(
            StepRecord(
                step,
                at,
                tuple(obs),
                a,
                names[a],
                reward,
                entropy,
                version,
                v if math.isfinite(v) else None,
                bool(o),
            )
            for step, at, obs, a, reward, entropy, version, v, o in zip(
                range(part.first, part.first + len(part)),
                part.at.tolist(),
                levels,
                part.action.tolist(),
                part.reward.tolist(),
                part.entropy.tolist(),
                part.version.tolist(),
                values,
                part.override.tolist(),
                strict=True,
            )
        )
        return SessionHistory(
            id=self.id,
            scenario=sc.name,
            reward=self.config.reward,
            variables=tuple(
                VariableInfo(name, n, labels)
                for name, n, labels in zip(space.variables, space.levels, space.labels, strict=True)
            ),
            actions=names,
            steps=steps,
            policy_version=version,
            mean_entropy=entropy,
            top3_share=top3 / steps if steps else None,
            first=first,
            records=records,
            top_value_share=top_value / steps if steps else None,
            cumulative_reward=reward_sum,
            plan_age=plan_age,
            explanation=explanation,
            operator=operator,
        )

    def model(self) -> ModelSnapshot:
        """The learned (effective) counts: flat cells, or a factored model's tables."""
        with self._lock:
            self._check_open()
            return self._model_snapshot()

    def _model_snapshot(self) -> ModelSnapshot:
        """(lock held) :meth:`model`'s snapshot."""
        c = self.agent.counts
        cells: tuple[tuple[int, int, int, int | float], ...] = ()
        factors: tuple[FactorTable, ...] = ()
        if isinstance(c, TransitionCounts):
            _, a, s, s2, n = c.cells()
            cells = tuple(
                (int(x), int(y), int(z), _count(m)) for x, y, z, m in zip(a, s, s2, n, strict=True)
            )
        elif isinstance(c, FactoredCounts):
            names = c.space.variables
            factors = tuple(
                FactorTable(
                    names[v],
                    tuple(names[p] for p in c.parents[v]),
                    tuple(tuple(tuple(float(x) for x in row) for row in m) for m in table),
                )
                for v, table in enumerate(c.factor_counts())
            )
        return ModelSnapshot(
            c.n_states,
            c.n_actions,
            c.prior,
            int(self.agent.steps),
            cells,
            float(c.n_samples),
            factors,
        )


@dataclass(frozen=True)
class NewLiveSession:
    """A session built but not yet recorded or served: the live object and its store row (see
    :meth:`SessionService.prepare <apomdp.service.sessions.SessionService.prepare>`)."""

    session: Session
    row: NewSession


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

    Raises
    ------
    ApomdpError
        If its configuration is refused by this version, or its logs are inconsistent.
    """
    config = SessionConfig.from_mapping(stored.config)
    tables = ValueTables.from_json(stored.values)
    setup = resolve(config, tables, max_states=max_states, max_bytes=None)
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
    session.replay(stored.steps, stored.plans, on_step)
    return session
