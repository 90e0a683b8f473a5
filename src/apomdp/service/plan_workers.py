"""Background re-plans solved in worker processes, off the service's GIL.

:class:`PlanWorkers` keeps ``N`` worker processes (fresh interpreters, so that they never inherit
the service's threads, locks or SQLite handles), each behind its own socket. A session's
background re-plan (:class:`~apomdp.agent.agent.PlanTask`: the learner copy, the previous plan,
the reward scheme, the planner and, for a strategy that draws when planning, a copy of the
random streams) is pickled, sent to the session's worker, solved there by :func:`solve_job` and
the result sent back with the streams' advanced position. The worker keeps what it received
as the session's mirror, so that the session's next re-plans ship only the samples learned
since (:mod:`apomdp.service.plan_mirror`); a session always goes to the same worker (chosen by
its id). The caller's thread waits on the socket without holding the GIL.

Optionally (``inline_seconds``, default :data:`INLINE_SECONDS`: off) a cheap re-plan, judged
from the session's previous ones (its first one is measured in the thread), is solved in the
caller's thread instead: a
small scenario's QMDP re-plan costs about what pickling its task and reply does, and the round
trip would only make the policy staler. It is the same function on the same detached task
(:meth:`PlanWorkers.worth_shipping`): both routes give the same plan and leave the random
streams at the same position.

A worker that dies (killed, out of memory) is noticed on its socket: it is replaced by a fresh
process and the re-plan is retried once there; if the retry fails too, the error is raised to
the caller (the session logs it and keeps its current policy). A worker exits by itself when
the service goes away (its socket is closed) and ignores ``SIGINT`` (Ctrl-C in a terminal goes
to the whole process group; the service shuts its workers down itself).
"""

from __future__ import annotations

import logging
import os
import pickle
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback
import zlib
from dataclasses import dataclass
from multiprocessing.connection import Connection

from apomdp.agent.agent import PlanResult, PlanTask
from apomdp.learning.streams import StreamState
from apomdp.service.plan_mirror import KeyedTask, MirrorCache, PlanDelta

logger = logging.getLogger(__name__)

#: One BLAS thread per worker (as :mod:`apomdp.cli.blas` sets for the command-line entry
#: points; a value already in the environment is kept): the solves are small products.
BLAS_THREADS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

#: How long :meth:`PlanWorkers.close` waits for a worker to exit before killing it (seconds).
EXIT_TIMEOUT = 5.0


#: Default :attr:`PlanWorkers.inline_seconds`: 0, every re-plan is shipped. Measured on 2
#: cores: pickling a task and its reply costs the service about 0.15 ms whatever the scenario
#: (3.6 KB for ``reduced``, 100 KB for ``full``) and the round trip delays the plan by 1 to 3 ms
#: under load, while a QMDP re-plan of these scenarios takes 0.15 to 0.4 ms on average (a few
#: ms at worst) and a posterior sample of ``full`` (psrl) 100 ms. Shipping every re-plan gave
#: the best step latencies, but made the background policies of 100-step ``reduced`` trials
#: 10 to 20 points of top-3 share worse than with threads (``apomdp conduct``); with 2 ms they
#: were as good as with threads (and the step latencies no better).
INLINE_SECONDS = 0.0

#: Weight of the newest sample in the running means of shipping and solve costs.
SHIP_SMOOTHING = 0.2


class PlanWorkerError(RuntimeError):
    """A re-plan failed in a worker process (the planner raised, or the worker died twice)."""


class PlanWorkersClosed(RuntimeError):
    """The worker processes were shut down (:meth:`PlanWorkers.close`)."""


@dataclass(frozen=True, eq=False)
class WorkerReply:
    """What a worker sends back for one task.

    Attributes
    ----------
    result
        The new plan (``None`` if the solve raised).
    streams
        The position of the task's random streams after the solve (``None`` if it has none).
    error
        The traceback of a solve that raised (``None`` if it succeeded).
    seconds
        CPU seconds the solve took.
    lost
        The task was a :class:`~apomdp.service.plan_mirror.PlanDelta` whose mirror the worker
        does not have (nothing was solved: ship the snapshot in full).
    """

    result: PlanResult | None
    streams: StreamState | None
    error: str | None = None
    seconds: float = 0.0
    lost: bool = False


def solve_task(task: PlanTask) -> WorkerReply:
    """Solve one re-plan (the job a worker runs; any process can run it).

    Parameters
    ----------
    task
        The re-plan, as :meth:`AlphaPOMDPAgent.plan_task(..., detach=True)
        <apomdp.agent.agent.AlphaPOMDPAgent.plan_task>` built it.

    Returns
    -------
    WorkerReply
        The plan and the streams' new position, or the traceback if the solve raised.
    """
    t0 = time.thread_time()
    try:
        result = task.run()
    except Exception:
        return WorkerReply(None, None, traceback.format_exc(), time.thread_time() - t0)
    streams = None if task.rng is None else task.rng.state()
    return WorkerReply(result, streams, None, time.thread_time() - t0)


def solve_job(job: PlanTask | KeyedTask | PlanDelta, mirrors: MirrorCache) -> WorkerReply:
    """Solve a task, or a session's re-plan against its mirror (see
    :mod:`apomdp.service.plan_mirror`), keeping the mirror up to date."""
    if isinstance(job, PlanTask):
        return solve_task(job)
    task = mirrors.task(job)
    if task is None:
        return WorkerReply(None, None, lost=True)
    reply = solve_task(task)
    if reply.result is None:
        mirrors.forget(job.key)
    else:
        mirrors.solved(job, task, reply.result)
    return reply


def solved(reply: WorkerReply) -> tuple[PlanResult, StreamState | None]:
    """The plan and the streams' new position of a successful ``reply``.

    Raises
    ------
    PlanWorkerError
        If the solve raised (with its traceback).
    """
    if reply.error is not None or reply.result is None:
        raise PlanWorkerError(f"re-plan failed:\n{reply.error}")
    return reply.result, reply.streams


def worker_main(fd: int) -> None:
    """A worker's loop on socket ``fd``: receive a pickled task, reply with the pickled
    :func:`solve_task`.

    The first message is the service's ``sys.path`` (so that the worker unpickles what the
    service pickles). Returns when the socket is closed (the service closed it, or went away).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    conn = Connection(fd)
    try:
        path: list[str] = pickle.loads(conn.recv_bytes())
    except (EOFError, OSError):
        return
    sys.path[:] = path + [p for p in sys.path if p not in path]
    mirrors = MirrorCache()
    while True:
        try:
            data = conn.recv_bytes()
        except (EOFError, OSError):
            return
        try:
            reply = solve_job(pickle.loads(data), mirrors)
            out = pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception:  # an unpicklable task or result
            out = pickle.dumps(WorkerReply(None, None, traceback.format_exc()))
        try:
            conn.send_bytes(out)
        except (EOFError, OSError):
            return


#: What a worker process runs (``python -c``; argument: its socket's file descriptor).
_ENTRY = (
    "import sys; from apomdp.service.plan_workers import worker_main; worker_main(int(sys.argv[1]))"
)


class _Worker:
    """One worker process and the service's end of its socket (started on first use).

    The worker is a fresh interpreter (not a fork: the service has threads, locks and SQLite
    handles; not :mod:`multiprocessing`'s ``spawn`` either, which re-imports the caller's main
    module), with one BLAS thread.
    """

    def __init__(self, index: int) -> None:
        self.index = index
        self.process: subprocess.Popen[bytes] | None = None
        self.conn: Connection | None = None

    def start(self) -> None:
        """Start the worker and send it the service's ``sys.path``."""
        mine, theirs = socket.socketpair()
        env = dict(os.environ)
        for name, value in BLAS_THREADS.items():
            env.setdefault(name, value)
        try:
            proc = subprocess.Popen(
                [sys.executable, "-c", _ENTRY, str(theirs.fileno())],
                pass_fds=(theirs.fileno(),),
                stdin=subprocess.DEVNULL,
                env=env,
            )
        except BaseException:
            mine.close()
            raise
        finally:
            theirs.close()
        conn = Connection(mine.detach())
        conn.send_bytes(pickle.dumps(list(sys.path)))
        self.process, self.conn = proc, conn

    def detach(self) -> tuple[Connection | None, subprocess.Popen[bytes] | None]:
        """(the pool's lock held) Forget the process and its socket; returns them for
        :func:`_stop`."""
        out = self.conn, self.process
        self.conn = self.process = None
        return out

    def describe(self) -> str:
        """``planner worker i (pid p``, for the log."""
        proc = self.process
        pid = "not started" if proc is None else f"pid {proc.pid}"
        return f"planner worker {self.index} ({pid}"


def _stop(
    conn: Connection | None, proc: subprocess.Popen[bytes] | None, timeout: float
) -> int | None:
    """Close a worker's socket (it exits), wait for it, kill it if it does not; its exit
    code."""
    if conn is not None:
        conn.close()
    if proc is None:
        return None
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait(timeout)


class PlanWorkers:
    """``N`` worker processes solving re-plans (see the module notes).

    Parameters
    ----------
    processes
        How many workers (``>= 1``); each solves one re-plan at a time. They are started by
        :meth:`start` (the service does so when its first background session is created),
        or else on first use.
    inline_seconds
        Re-plans expected (from the session's previous ones) to take less CPU seconds than
        this are solved in the caller's thread (default :data:`INLINE_SECONDS`; 0: none).

    Notes
    -----
    :meth:`solve` is called from several threads at once (at most ``processes`` at a time
    run; more wait for a free worker). Counters of the work done are in :attr:`stats`.
    """

    def __init__(self, processes: int, inline_seconds: float = INLINE_SECONDS) -> None:
        if processes < 1:
            raise ValueError(f"processes must be >= 1, got {processes}")
        if not inline_seconds >= 0:
            raise ValueError(f"inline_seconds must be >= 0, got {inline_seconds}")
        self.processes = int(processes)
        self._all = [_Worker(i) for i in range(self.processes)]
        self._idle = list(reversed(self._all))  # a stack: the warmest last
        self._free = threading.Condition(threading.Lock())
        self._lock = threading.Lock()
        self._closed = False
        #: Counters: tasks solved in workers, bytes pickled to and from them, workers
        #: restarted, and solves kept in the caller's thread (:meth:`worth_shipping`).
        self.stats = {
            "tasks": 0,
            "bytes_sent": 0,
            "bytes_received": 0,
            "restarts": 0,
            "in_thread": 0,
        }
        #: Re-plans expected to take less CPU seconds stay in the planner thread
        #: (:meth:`worth_shipping`); 0 ships every one.
        self.inline_seconds = float(inline_seconds)
        #: Running mean of the caller's CPU seconds to pickle a task and unpickle its reply.
        self.ship_seconds = 0.0

    def start(self) -> None:
        """Start the workers not running yet (without waiting for them to be ready), so that
        the first re-plans do not wait for an interpreter to start."""
        with self._lock:
            if self._closed:
                return
            for w in self._all:
                if w.conn is None:
                    w.start()

    def pids(self) -> list[int]:
        """The process ids of the workers running now."""
        with self._lock:
            return [w.process.pid for w in self._all if w.process is not None]

    def worth_shipping(self, solve_seconds: float | None) -> bool:
        """Whether a re-plan expected to take ``solve_seconds`` of CPU is shipped to a worker
        rather than solved in the caller's thread (``None``: a session's first re-plan, whose
        cost is unknown: solved in the thread, and measured, unless :attr:`inline_seconds` is
        0).

        Shipping costs the service's process the pickling (:attr:`ship_seconds`, measured)
        and a few thread hand-offs, and delays the plan by the round trip (a staler policy);
        it is worth it for solves that would hold the GIL long (at least
        :attr:`inline_seconds`). Either route gives the same plan: the same function on the
        same detached task.
        """
        if self.inline_seconds <= 0:
            return True
        return solve_seconds is not None and solve_seconds >= self.inline_seconds

    def solve_here(self, task: PlanTask) -> WorkerReply:
        """Solve ``task`` in the caller's thread (what a worker would do; counted)."""
        with self._lock:
            self.stats["in_thread"] += 1
        return solve_task(task)

    def solve(self, task: PlanTask | KeyedTask | PlanDelta) -> WorkerReply:
        """Solve ``task`` in a worker (see :func:`solved` for its plan and streams).

        A session's re-plan (a :class:`~apomdp.service.plan_mirror.KeyedTask` or
        :class:`~apomdp.service.plan_mirror.PlanDelta`) goes to the worker that keeps the
        session's mirror; a delta that worker cannot apply comes back ``lost``.

        Raises
        ------
        PlanWorkerError
            If the worker died on the task and again on its retry in a fresh process.
        PlanWorkersClosed
            If the workers were shut down.
        """
        t0 = time.thread_time()
        data = pickle.dumps(task, protocol=pickle.HIGHEST_PROTOCOL)
        cost = time.thread_time() - t0
        worker = self._take(None if isinstance(task, PlanTask) else task.key)
        try:
            out = self._exchange(worker, data)
        finally:
            with self._free:
                self._idle.append(worker)
                self._free.notify_all()
        t0 = time.thread_time()
        reply: WorkerReply = pickle.loads(out)
        cost += time.thread_time() - t0
        with self._lock:
            self.ship_seconds += SHIP_SMOOTHING * (cost - self.ship_seconds)
        return reply

    def _take(self, key: str | None) -> _Worker:
        """Wait for an idle worker: the warmest, or for a session's re-plan (``key``) the
        one worker that keeps its mirror (chosen by the key, so always the same)."""
        with self._free:
            if key is None:
                self._free.wait_for(lambda: bool(self._idle))
                return self._idle.pop()
            mine = self._all[zlib.crc32(key.encode()) % self.processes]
            self._free.wait_for(lambda: mine in self._idle)
            self._idle.remove(mine)
            return mine

    def _exchange(self, worker: _Worker, data: bytes) -> bytes:
        """Send ``data`` to ``worker`` and read its reply; a dead worker is replaced once."""
        for attempt in (1, 2):
            with self._lock:
                if self._closed:
                    raise PlanWorkersClosed("planner processes: shut down")
                if worker.conn is None:
                    worker.start()
                conn = worker.conn
            assert conn is not None
            try:
                conn.send_bytes(data)
                out = conn.recv_bytes()
            except (EOFError, OSError) as e:
                with self._lock:
                    if self._closed:
                        raise PlanWorkersClosed("planner processes: shut down") from e
                    self.stats["restarts"] += 1
                    what = worker.describe()
                    dead = worker.detach()
                code = _stop(*dead, EXIT_TIMEOUT)
                what = f"{what}, exit code {code})"
                if attempt == 2:
                    logger.error("%s died again on the retried re-plan; giving up on it", what)
                    raise PlanWorkerError(f"{what} died twice on one re-plan") from e
                logger.warning("%s died during a re-plan; retrying it in a fresh process", what)
                continue
            with self._lock:
                self.stats["tasks"] += 1
                self.stats["bytes_sent"] += len(data)
                self.stats["bytes_received"] += len(out)
            return out
        raise AssertionError("unreachable")

    def close(self, timeout: float = EXIT_TIMEOUT) -> None:
        """Stop every worker (closing its socket; killing it after ``timeout`` seconds).

        A solve still waiting on a worker then raises :class:`PlanWorkersClosed`.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            dead = [w.detach() for w in self._all]
        for conn, proc in dead:
            _stop(conn, proc, timeout)
