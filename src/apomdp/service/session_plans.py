"""A live session's background re-plans, as a mixin of :class:`~apomdp.service.session.Session`.

A re-plan that falls due on a step (with ``replan="background"``) is solved off the session's
lock: on a planner thread from a snapshot, or in the session's worker process
(:mod:`apomdp.service.plan_workers`) from a detached task or only the samples learned since
(:mod:`apomdp.service.plan_mirror`). At most one runs per session; one that falls due meanwhile
is coalesced into a single re-plan afterwards. A finished plan is logged ("snapshot after step
``k``, installed after step ``j``") before it is installed, so that a replay installs it at the
same point.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import Executor
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from apomdp.agent.agent import AlphaPOMDPAgent, PlanResult, PlanTask
from apomdp.agent.plan_codec import encode_plan
from apomdp.errors import ApomdpError
from apomdp.learning.learners import TransitionLearner
from apomdp.learning.streams import StreamState
from apomdp.service.plan_mirror import KeyedTask, MirrorLink, PlanDelta
from apomdp.service.plan_workers import SHIP_SMOOTHING, PlanWorkers, PlanWorkersClosed, solved
from apomdp.service.store import Store

FloatArray = NDArray[np.float64]

#: A background re-plan: a snapshot solved on the planner thread, a detached task solved
#: there, or a session's re-plan for its worker process (:mod:`apomdp.service.plan_mirror`).
PlanJob = tuple[TransitionLearner, FloatArray, PlanResult] | PlanTask | KeyedTask | PlanDelta

logger = logging.getLogger("apomdp.service.session")

#: A session's last plan is stored again once this many seconds or :data:`LAST_PLAN_PLANS`
#: plans have passed (see :meth:`BackgroundPlanning.keep_plan`): storing one costs the service
#: about 0.45 ms (``full``), a takeover solves the plans since the last one stored.
LAST_PLAN_SECONDS = 5.0
LAST_PLAN_PLANS = 100


class BackgroundPlanning:
    """Start, solve and install a session's background re-plans.

    The attributes below are the :class:`~apomdp.service.session.Session`'s own.
    """

    id: str
    agent: AlphaPOMDPAgent
    steps: int
    closed: bool
    mirror: MirrorLink | None
    _lock: threading.Condition
    _store: Store
    _executor: Executor
    _workers: PlanWorkers | None
    _planning: bool
    _dirty: bool
    _epoch: int
    _plans: int
    _plan_samples: int
    _last_snapshot: int
    _solve_seconds: float | None
    _step_draws: bool
    _plan_kept: int
    _plan_kept_at: float
    _plan_waiters: list[Callable[[], None]]

    if TYPE_CHECKING:  # provided by Session

        @property
        def background(self) -> bool: ...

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
            self._planned()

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
                self._planned()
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
                except ApomdpError as e:  # (the store failed, or another replica has it now)
                    logger.warning("session %s: plan not installed: %s", self.id, e)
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
                self.keep_plan(force=False)
                if self._dirty:
                    self._start_plan()
                else:
                    self._planning = False
            finally:
                self._planned()

    def _planned(self) -> None:
        """(lock held) A re-plan ended (installed or not): wake the steps waiting for it, and
        call the callbacks :meth:`when_planned` registered."""
        self._lock.notify_all()
        waiters, self._plan_waiters = self._plan_waiters, []
        for callback in waiters:
            callback()

    def when_planned(self, callback: Callable[[], None]) -> bool:
        """Call ``callback`` (cheap, from the planner thread) once the re-plan running now
        ends; ``False`` if none is running (it is then not called)."""
        with self._lock:
            if not self._planning:
                return False
            self._plan_waiters.append(callback)
            return True

    def keep_plan(self, force: bool = True) -> None:
        """(lock held) Store the acting plan as the session's last (``force``: now; else once
        :data:`LAST_PLAN_SECONDS` or :data:`LAST_PLAN_PLANS` have passed), so that a restore
        or a takeover installs it instead of solving the session's plans again (see
        :meth:`SessionReplay.replay`).

        Only a session that re-plans in the background and draws nothing at random keeps one
        (its plans are then a function of the logs alone). A failure is logged, not raised:
        the stored plan is a cache.
        """
        if not self.background or self.agent.rng is not None or self._plans == 0:
            return
        now = time.monotonic()
        recent = now - self._plan_kept_at < LAST_PLAN_SECONDS
        few = self._plans - self._plan_kept < LAST_PLAN_PLANS
        if self._plan_kept == self._plans or (recent and few and not force):
            return
        try:
            self._store.save_last_plan(self.id, self._plans, encode_plan(self.agent.plan_result))
        except ApomdpError as e:
            logger.warning("session %s: last plan not stored: %s", self.id, e)
            return
        self._plan_kept, self._plan_kept_at = self._plans, now

    def _not_installed(self) -> None:
        """(lock held) A re-plan ended without a plan to install."""
        self._planning = False
        if self.mirror is not None:
            self.mirror.lost()

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Wait until no background re-plan is running or pending; whether it is idle."""
        with self._lock:
            return self._lock.wait_for(lambda: not self._planning, timeout)
