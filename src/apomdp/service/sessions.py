"""The session service: creates, steps, reports, deletes and restores sessions.

This is the domain layer of the robot side; it knows nothing about HTTP, ROS or terminals.
Every session and every step is written to the store before any reply; :meth:`SessionService.
restore` rebuilds sessions from the store after a restart (see :mod:`apomdp.service.session`).
A session may join a population, whose sessions its prior is fit from when it is created
(:mod:`apomdp.service.populations`).
"""

from __future__ import annotations

import contextlib
import logging
import os
import threading
import time
import uuid
from collections.abc import Iterable, Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from apomdp.agent.cost import calibrate
from apomdp.agent.memory import agent_memory, human
from apomdp.config.kinds import shown
from apomdp.config.session import SessionConfig, check_name
from apomdp.config.session_setup import (
    DEFAULT_MAX_SESSION_BYTES,
    DEFAULT_MAX_STATES,
    DEFAULT_SOLVE_SECONDS,
    SessionSetup,
    pin_defaults,
    resolve,
    with_seed,
)
from apomdp.errors import ApomdpError, ValidationError
from apomdp.service.errors import Conflict, LimitExceeded, NotFound, Unavailable
from apomdp.service.history import HISTORY_PAGE
from apomdp.service.leases import Leases
from apomdp.service.plan_workers import INLINE_SECONDS, PlanWorkers
from apomdp.service.planner_defaults import DEFAULT_PLAN_WAIT_MS, default_threads
from apomdp.service.populations import (
    DEFAULT_KIND,
    PopulationPreviews,
    check_learner,
    join,
    layout_of,
    prior_bytes,
)
from apomdp.service.session import NewLiveSession, Session
from apomdp.service.session_restore import RESTORE_MAX_STATES, restore_session
from apomdp.service.session_types import StudyBinding
from apomdp.service.step_keys import check_request_key
from apomdp.service.store import NewSession, Store, StoreError, insert_session
from apomdp.service.studies import StudyRegistry
from apomdp.service.views import (
    ModelSnapshot,
    PopulationSummary,
    SessionHistory,
    SessionStatus,
    StepResult,
)

logger = logging.getLogger(__name__)


#: Most sessions one service keeps.
DEFAULT_MAX_SESSIONS = 10_000


def planner_pools(processes: int | None, threads: int | None) -> tuple[int, int]:
    """``(processes, threads)`` of the planner pool, checked (one of them is 0).

    Raises
    ------
    ValidationError
        If a size is below 1, or both are given.
    """
    for name, n in (("planner_processes", processes), ("planner_threads", threads)):
        if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
            raise ValidationError(name, f"must be an integer >= 1, got {shown(n)}")
    if processes is not None and threads is not None:
        raise ValidationError(
            "planner_processes", "give planner processes or planner threads, not both"
        )
    if processes is not None:
        return processes, 0
    if threads is not None:
        return 0, threads
    return 0, default_threads(os.cpu_count())


def check_solve_seconds(seconds: object) -> None:
    """Refuse a solve budget that is not a number of seconds in ``(0, 1e6]``.

    Raises
    ------
    ValidationError
        Naming ``solve_seconds``.
    """
    if isinstance(seconds, bool) or not isinstance(seconds, int | float) or not 0 < seconds <= 1e6:
        raise ValidationError("solve_seconds", f"must be in (0, 1e6] seconds, got {shown(seconds)}")


class SessionService:
    """Creates, steps, reports, deletes and restores sessions.

    Parameters
    ----------
    store
        Where every session and step is written (before any reply).
    planner_processes
        Solve background re-plans in this many worker processes (``>= 1``; see
        :mod:`apomdp.service.plan_workers`), off the service's GIL.
    planner_threads
        Solve them instead on a pool of this many threads (``>= 1``) of the service's process.
        Give at most one of the two; by default (neither) ``min(4, cores)`` threads, which
        start nothing (``apomdp serve`` asks for :func:`default_planners` instead: worker
        processes, measured faster under load).
    planner_inline_ms
        With worker processes, a session's re-plans expected to take less CPU than this
        (milliseconds, from its previous ones) stay in the planner thread (0: ship all; see
        :data:`~apomdp.service.plan_workers.INLINE_SECONDS`).
    max_states
        Largest scenario (in flat states) a new session may use.
    max_sessions
        Most sessions kept at once.
    max_session_bytes
        Largest estimated memory of a new session (see
        :data:`~apomdp.config.session_setup.DEFAULT_MAX_SESSION_BYTES`).
    solve_seconds
        Longest one solve may take: a new session whose estimated solve is longer is refused
        (:func:`~apomdp.config.session_setup.check_solve_cost`), and every solve (a create's,
        a re-plan's, a restore's) is stopped there, keeping its last iterate (see
        :data:`~apomdp.config.session_setup.DEFAULT_SOLVE_SECONDS`).

    Notes
    -----
    Steps on one session are serialised by its lock; steps on different sessions run in
    parallel (the store serialises only the short commits). Each session has at most one
    background re-plan running at a time, whichever the pool.
    """

    def __init__(
        self,
        store: Store,
        planner_threads: int | None = None,
        max_states: int = DEFAULT_MAX_STATES,
        max_sessions: int = DEFAULT_MAX_SESSIONS,
        max_session_bytes: int = DEFAULT_MAX_SESSION_BYTES,
        *,
        planner_processes: int | None = None,
        planner_inline_ms: float = INLINE_SECONDS * 1e3,
        solve_seconds: float = DEFAULT_SOLVE_SECONDS,
        plan_wait_ms: float = DEFAULT_PLAN_WAIT_MS,
    ) -> None:
        processes, threads = planner_pools(planner_processes, planner_threads)
        check_solve_seconds(solve_seconds)
        calibrate()  # the solve estimates' reference, timed while the service is quiet
        if not isinstance(planner_inline_ms, int | float) or not planner_inline_ms >= 0:
            raise ValidationError(
                "planner_inline_ms", f"must be a number >= 0, got {shown(planner_inline_ms)}"
            )
        if (
            isinstance(plan_wait_ms, bool)
            or not isinstance(plan_wait_ms, int | float)
            or not (0 <= plan_wait_ms <= 10_000)
        ):
            raise ValidationError(
                "plan_wait_ms", f"must be in [0, 10000] ms, got {shown(plan_wait_ms)}"
            )
        #: Seconds a step waits for its session's re-plan still running.
        self.plan_wait = float(plan_wait_ms) / 1e3
        store.serve()  # SQLite: its one writer; PostgreSQL: one of its replicas
        self.store = store
        #: The sessions' leases when the store is shared by replicas (``None``: one writer).
        self.leases: Leases | None = getattr(store, "leases", None)
        if self.leases is not None:
            self.leases.on_release = self._let_go
        #: The worker processes solving background re-plans (``None``: threads do).
        self.workers = PlanWorkers(processes, planner_inline_ms / 1e3) if processes else None
        self.max_states = int(max_states)
        self.max_session_bytes = int(max_session_bytes)
        self.max_sessions = int(max_sessions)
        self.solve_seconds = float(solve_seconds)
        # With worker processes, these threads carry the re-plans to the workers and wait for
        # them: one per worker (a second one would only wait for the same worker, and wake
        # whenever it is handed back: measured, p99 26 against 13 ms at 600 steps/s). Solving
        # the cheap re-plans in place (planner_inline_ms) needs the thread pool's number.
        if processes:
            threads = processes
            if planner_inline_ms > 0:
                threads = max(processes, default_threads(os.cpu_count()))
        self._executor = ThreadPoolExecutor(threads, thread_name_prefix="apomdp-plan")
        self._sessions: dict[str, Session] = {}
        self._taking: dict[str, threading.Lock] = {}  # (see _take)
        self._rebuilding: set[str] = set()
        self._lock = threading.Lock()
        self._creating = threading.Lock()  # (see creating)
        self._closed = False
        self._restoring: tuple[int, int] | None = None
        self.restore_errors: dict[str, str] = {}
        self._previews = PopulationPreviews(store)
        #: The user studies whose sessions this service runs.
        self.studies = StudyRegistry(self)

    # ---------------------------------------------------------------- helpers
    def _check_ready(self) -> None:
        """(lock held) Refuse requests while shutting down or restoring."""
        if self._closed:
            raise Unavailable("service: shutting down")
        if self._restoring is not None:
            done, total = self._restoring
            raise Unavailable(f"service: restoring sessions ({done} of {total}); retry shortly")

    @property
    def restoring(self) -> tuple[int, int] | None:
        """``(restored, total)`` while :meth:`restore` runs, else ``None``."""
        return self._restoring

    def _session(self, session_id: str) -> Session:
        with self._lock:
            self._check_ready()
            s = self._sessions.get(session_id)
        if self.leases is not None:
            if s is not None and self.leases.generation(session_id) is None:  # lost
                self._let_go(session_id, False)
                s = None
            if s is None:
                return self._take(session_id)
        if s is None:
            raise NotFound("session", f"no session {shown(session_id)}")
        return s

    def _take(self, session_id: str) -> Session:
        """(a replica) Serve a stored session another replica held, or none did since this
        one started: take its lease (:meth:`Leases.acquire`) and rebuild it from the store.

        Raises
        ------
        NotFound
            If no such session is stored.
        LeaseLost
            If its holder keeps it.
        StoreError
            If it cannot be rebuilt (the reason is logged and kept in :attr:`restore_errors`).
        """
        assert self.leases is not None
        # One lock per session id, kept (one rebuild at a time, ever: two would each serve a
        # session object of their own under one lease, and the older one would write stale).
        with self._lock:
            lock = self._taking.setdefault(session_id, threading.Lock())
        with lock:
            with self._lock:
                self._check_ready()
                s = self._sessions.get(session_id)
            if s is not None:  # (taken by a request that came first)
                return s
            with self._lock:
                self._rebuilding.add(session_id)  # (a hand-over asked meanwhile waits)
            try:
                try:
                    self.leases.acquire(session_id)
                except NotFound:  # (no such session: its lock guards nothing)
                    with self._lock:
                        self._taking.pop(session_id, None)
                    raise
                s = self._restore_one(session_id)
            finally:
                with self._lock:
                    self._rebuilding.discard(session_id)
            if s is None:
                self.leases.release(session_id)
                why = self.restore_errors.get(session_id)
                if why is None:
                    raise NotFound("session", f"no session {shown(session_id)}")
                raise StoreError(f"db: session {session_id} cannot be rebuilt: {why}")
            with self._lock:
                self._sessions[session_id] = s
            return s

    def _let_go(self, session_id: str, wanted: bool) -> None:
        """(a replica) Stop serving a session whose lease is lost, or (``wanted``) that another
        replica asks for: once the step it may be writing is done, hand its lease over."""
        assert self.leases is not None
        with self._lock:
            if wanted and session_id in self._rebuilding:  # being rebuilt: asked again soon
                return
            s = self._sessions.get(session_id)
        if s is not None:
            # Closed before it leaves the table: until then a request finds it (and is told
            # it moved), so no rebuild can start beside it, and none sees it valid under a
            # lease taken again meanwhile (the race test caught a stale twin writing).
            with s._lock:
                if wanted:
                    s.keep_plan()  # so that the next holder need not solve it again
                s.closed = True
                s.moved = True
                s._lock.notify_all()
        try:
            if wanted:  # (a lost lease is forgotten already: by the fence or the renewal)
                self.leases.release(session_id)
        finally:
            if s is not None:
                with self._lock:
                    if self._sessions.get(session_id) is s:
                        del self._sessions[session_id]

    # ------------------------------------------------------------------- API
    def restore(self, ids: Iterable[str] | None = None) -> int:
        """Load and replay stored sessions (all, or only ``ids``); returns how many.

        A session that cannot be restored (an unreadable record, a configuration this version
        refuses, an inconsistent log) is skipped, logged and listed in :attr:`restore_errors`;
        the others are served. While it runs, requests are refused with
        :class:`~apomdp.service.errors.Unavailable` (HTTP 503) instead of waiting.
        """
        wanted = self.store.session_ids() if ids is None else list(ids)
        done = 0
        with self._lock:
            self._restoring = (0, len(wanted))
        try:
            self.studies.restore()
            for k, sid in enumerate(wanted):
                with self._lock:
                    if self._closed:
                        break
                    self._restoring = (k, len(wanted))
                    if sid in self._sessions:
                        continue
                if self.leases is not None and not self._lease_free(sid):
                    continue  # another replica serves it (or it was deleted meanwhile)
                session = self._restore_one(sid)
                if session is not None:
                    with self._lock:
                        self._sessions[sid] = session
                    done += 1
        finally:
            with self._lock:
                self._restoring = None
        return done

    def _lease_free(self, sid: str) -> bool:
        """(a replica, restoring) Take ``sid``'s lease if no live replica holds it."""
        assert self.leases is not None
        try:
            return self.leases.try_acquire(sid) is not None
        except NotFound:
            return False

    def _restore_one(self, sid: str) -> Session | None:
        """One stored session rebuilt, or ``None`` (missing, or skipped with its reason)."""
        try:
            stored = self.store.load(sid)
            if stored is None:
                return None
            if not isinstance(stored.config, Mapping) or not isinstance(stored.values, Mapping):
                raise StoreError(f"db: session {sid} has a corrupt record (not JSON objects)")
            # A stored session was accepted when it was created: restore it whatever the limits.
            limit = max(self.max_states, RESTORE_MAX_STATES)
            study = None if stored.study is None else self.studies.binding(stored.study)
            session = restore_session(
                stored, self.store, self._executor, max_states=limit, workers=self.workers,
                study=study, time_limit=self.solve_seconds,
            )  # fmt: skip
            session.plan_wait = self.plan_wait
            return session
        except (ApomdpError, TypeError, ValueError, KeyError, OverflowError) as e:  # NotFound too
            logger.error("session %s not restored: %s", sid, e)
            self.restore_errors[sid] = str(e)
            return None

    def create(
        self, config: SessionConfig | Mapping[str, Any], session_id: str | None = None
    ) -> str:
        """Start a session; returns its id.

        Parameters
        ----------
        config
            The session's configuration.
        session_id
            Its id (see :func:`~apomdp.config.session.check_name`); default a new random one.

        Raises
        ------
        ValidationError
            Naming the offending field (nothing is recorded then).
        Conflict
            Naming ``session``, if ``session_id`` is taken (also by a create racing this one).

        Notes
        -----
        In a population, the prior is fit here, from the population's stored sessions as they
        are now (:func:`~apomdp.service.populations.join`), and recorded with the session in
        one transaction; the kind left out is recorded as ``mixture``.
        """
        new = self.prepare(config, session_id)
        with self.creating([new.session.id]):
            with self.store.transaction("create the session") as db:
                insert_session(db, new.row)
                self.store.own(db, [new.session.id])
            self.add([new])
        return new.session.id

    @contextlib.contextmanager
    def creating(self, ids: Iterable[str]) -> Iterator[None]:
        """Record and :meth:`add` prepared sessions ``ids`` inside this: one creation at a
        time, with the ids checked free first, so two racing creates of one id give one
        session and one :class:`~apomdp.service.errors.Conflict`, never a storage error.

        Raises
        ------
        Conflict
            Naming ``session``, if one of ``ids`` is taken.
        """
        with self._creating:
            with self._lock:
                for sid in ids:
                    self._check_free(sid)
            yield

    def _check_free(self, session_id: str) -> None:
        """(lock held) Refuse an id that a served or stored session has."""
        if session_id in self._sessions or session_id in self.store.session_ids():
            raise Conflict("session", f"{session_id!r} exists already")

    def check(self, config: SessionConfig | Mapping[str, Any]) -> None:
        """Check a configuration against this service's limits (states, memory, solve budget)
        as a create would, without building or recording anything.

        Raises
        ------
        ValidationError
            Naming the offending field.
        """
        cfg = config if isinstance(config, SessionConfig) else SessionConfig.from_mapping(config)
        self._resolve(pin_defaults(with_seed(cfg)))

    def _resolve(self, cfg: SessionConfig) -> SessionSetup:
        return resolve(
            cfg, max_states=self.max_states, max_bytes=self.max_session_bytes,
            solve_budget=self.solve_seconds,
        )  # fmt: skip

    def prepare(
        self,
        config: SessionConfig | Mapping[str, Any],
        session_id: str | None = None,
        study: StudyBinding | None = None,
    ) -> NewLiveSession:
        """A session checked and built but not yet recorded or served (see :meth:`create`):
        record its ``row`` (:func:`~apomdp.service.store.insert_session`), then :meth:`add` it.

        Raises
        ------
        ValidationError, LimitExceeded, Unavailable
            As :meth:`create` does; nothing is recorded.
        """
        cfg = config if isinstance(config, SessionConfig) else SessionConfig.from_mapping(config)
        if session_id is not None:
            check_name(session_id, "session")
        cfg = pin_defaults(with_seed(cfg))
        if cfg.population is not None and "population_prior" not in cfg.options.given:
            cfg = cfg.replace(population_prior=DEFAULT_KIND)
        setup = self._resolve(cfg)
        check_learner(cfg.population_prior, setup.agent.learning)
        with self._lock:
            self._check_ready()
            if len(self._sessions) >= self.max_sessions:
                raise LimitExceeded(f"sessions: at most {self.max_sessions} sessions at once")
            if session_id is not None:
                self._check_free(session_id)
        sid = session_id if session_id is not None else uuid.uuid4().hex
        membership, prior = None, None
        if cfg.population is not None:
            sc = setup.scenario
            layout = layout_of(setup.agent.learning, sc.space, sc.n_actions)
            membership, prior = join(
                self.store, cfg.population, cfg.population_prior, sc.n_states, sc.n_actions,
                cfg.seed, tuple(cfg["spawn_key"]), float(cfg["prior"]), layout,
            )  # fmt: skip
            if prior is not None and self.max_session_bytes is not None:
                need = agent_memory(setup.agent).total + prior_bytes(prior)
                if need > self.max_session_bytes:
                    raise ValidationError(
                        "population_prior",
                        f"with its {prior.kind} prior ({prior.n_types} types) the session needs "
                        f"about {human(need)}; this service allows {human(self.max_session_bytes)}"
                        " per session (--max-session-bytes)",
                    )
        created = time.time()
        session = Session(
            sid, cfg, setup, created, self.store, self._executor, membership, prior, self.workers,
            study,
        )  # fmt: skip
        session.plan_wait = self.plan_wait
        link = None if study is None else study.link
        row = NewSession(sid, cfg.to_json(), setup.tables.to_json(), created, membership, link)
        return NewLiveSession(session, row)

    def add(self, sessions: Sequence[NewLiveSession]) -> None:
        """Serve sessions of :meth:`prepare` whose rows are recorded."""
        with self._lock:
            for new in sessions:
                self._sessions[new.session.id] = new.session

    def step(
        self,
        session_id: str,
        observation: Sequence[int | str] | Mapping[str, int | str],
        key: str | None = None,
        wait: bool = True,
    ) -> StepResult:
        """One step of a session (see :meth:`Session.step`); ``key`` is the client's request
        key (:func:`~apomdp.service.step_keys.check_request_key`): a step repeating the key of
        an earlier one is answered with its reply, not learned again; ``wait=False``: the
        caller waited for the session's running re-plan already (:meth:`waiting_session`)."""
        if key is not None:
            check_request_key(key)
        return self._session(session_id).step(observation, key, wait)

    def quick_step(self, session_id: str) -> bool:
        """Whether a step of session ``session_id`` is quick enough to run on the caller's
        event loop rather than on a worker thread.

        It is when the step neither solves nor waits: the session re-plans in the background
        on worker processes (a step only hands the re-plan over) and the store does not wait
        for the disk at each commit (not ``durable``). A thread hop then costs more than the
        step (the loop and the thread take turns on the GIL), so the fast path runs it in
        place (:mod:`apomdp.http.fast_step`). Re-plans on threads of this process keep the
        step on a thread too: the loop would wait for the GIL behind their solves.

        Raises
        ------
        NotFound, Unavailable
            As :meth:`step` does.
        """
        s = self._session(session_id)
        return self._quick(s) and not s.stepping_fast  # (which may wait for the re-plan)

    def _quick(self, s: Session) -> bool:
        return s.background and self.workers is not None and not self.store.durable

    def waiting_session(self, session_id: str) -> Session | None:
        """The session if a quick step of it (:meth:`quick_step`) would first wait for its
        running re-plan (:attr:`Session.stepping_fast`): the caller may wait on its event loop
        (:meth:`Session.when_planned`), then step it in place with ``wait=False``.

        Raises
        ------
        NotFound, Unavailable
            As :meth:`step` does.
        """
        s = self._session(session_id)
        return s if self._quick(s) and s.stepping_fast else None

    def get(self, session_id: str) -> SessionStatus:
        """A session's status."""
        return self._session(session_id).status()

    def model(self, session_id: str) -> ModelSnapshot:
        """A session's learned counts."""
        return self._session(session_id).model()

    def history(self, session_id: str, since: int = 0, limit: int = HISTORY_PAGE) -> SessionHistory:
        """A session's figures now and its steps after step ``since`` (see
        :meth:`Session.history`)."""
        return self._session(session_id).history(since, limit)

    def population(self, name: str, kind: str = DEFAULT_KIND) -> PopulationSummary:
        """A population's sessions and the prior of kind ``kind`` a new session would start
        from now (see :class:`~apomdp.service.populations.PopulationPreviews`).

        Raises
        ------
        NotFound
            If no stored session is in population ``name``.
        ValidationError
            Naming ``prior`` for an unknown kind.
        """
        if kind not in ("none", "pooled", "mixture"):
            raise ValidationError("prior", f"unknown {kind!r} (choose from none, pooled, mixture)")
        with self._lock:
            self._check_ready()
        return self._previews.summary(name, kind)

    def session(self, session_id: str) -> Session:
        """The live session object (for in-process users such as ``interact``)."""
        return self._session(session_id)

    def served(self, session_id: str) -> Session | None:
        """The live session if this service writes it now (``None``: another replica does,
        or there is none); unlike :meth:`session`, never takes it over."""
        with self._lock:
            s = self._sessions.get(session_id)
        if s is not None and self.leases is not None and self.leases.generation(session_id) is None:
            return None
        return s

    @property
    def shared(self) -> bool:
        """Whether the store is shared with other replicas (PostgreSQL)."""
        return self.leases is not None

    def delete(self, session_id: str) -> None:
        """End a session and delete it from the store (it stays deleted after a restart).

        Raises
        ------
        Conflict
            For a session of a study (its data belongs to the study: exclude it instead).
        """
        s = self._session(session_id)
        if s.study is not None:
            raise Conflict(
                "session",
                f"{session_id} belongs to study {s.study.link.study} and is kept; exclude it from "
                "the analysis instead",
            )
        with s._lock:
            s._check_open()
            self.store.delete_session(session_id)
            s.closed = True
            s._lock.notify_all()
        with self._lock:
            self._sessions.pop(session_id, None)
            self._taking.pop(session_id, None)  # (nothing left to rebuild)
        if self.leases is not None:
            self.leases.forget(session_id)  # (its lease row went with it)

    def list(self) -> list[SessionStatus]:
        """Every live session's status, oldest first (a replica: the sessions it serves)."""
        with self._lock:
            self._check_ready()
            sessions = sorted(self._sessions.values(), key=lambda s: (s.created, s.id))
        out = []
        for s in sessions:
            try:
                out.append(s.status())
            except NotFound:
                continue
        return out

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Wait for every background re-plan to finish; whether all did in time."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._lock:
            sessions = list(self._sessions.values())
        for s in sessions:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            if not s.wait_idle(left):
                return False
        return True

    def check_ready(self) -> None:
        """Raise :class:`~apomdp.service.errors.Unavailable` while shutting down or restoring."""
        with self._lock:
            self._check_ready()

    def stop_writes(self) -> None:
        """Refuse new requests and every write to the store from now on (what a server that
        is stopping does before it answers the requests it cuts short)."""
        with self._lock:
            self._closed = True
        self.store.stop_writes()

    def close(self, timeout: float = 30.0) -> None:
        """Refuse new requests, let running re-plans finish (and be logged), stop the planner
        pool (worker processes are waited for, and killed if they hang), close the store."""
        with self._lock:
            self._closed = True
        self.wait_idle(timeout)
        if self.workers is not None:
            self.workers.close()  # a solve still running is abandoned (not installed)
        self._executor.shutdown(wait=True, cancel_futures=True)
        self.store.close()
