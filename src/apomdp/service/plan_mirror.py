"""Re-plans shipped as deltas: a worker process keeps a mirror of each session it plans for.

A background re-plan in a worker process (:mod:`apomdp.service.plan_workers`) needs the
session's learner, its previous plan and its reward scheme: about 80 KB pickled for the ``full``
scenario, most of it unchanged since the session's previous re-plan. Pickling it, copying it
through the socket and unpickling it cost the service's process more than the step itself.

So the first re-plan of a session ships everything (:class:`KeyedTask`), and the worker keeps
what it received and the plan it returned as the session's *mirror*. Later re-plans ship a
:class:`PlanDelta`: the samples the session learned since (in the order it learned them) and
the belief and random streams of the moment. The worker records the samples into a copy of
its mirror's learner — the same calls on the same learner, hence the same counts, bit for bit —
and solves from its mirror's previous plan, which is the plan the session installed: the same
task as a full snapshot, so the same plan (a test compares them).

Either side can lose the thread, and then the next re-plan ships in full:

- the session's side (:class:`MirrorLink`) only sends a delta while the agent still has the
  learner object, the plan, the reward scheme, the planner and the belief updater the mirror
  was built from (a rolled-back step replaces the learner; a plan that was not installed, or
  a new reward scheme, breaks the chain too);
- the worker answers a delta whose mirror it does not have at that position (a fresh worker
  after a crash, a mirror evicted from its :data:`MIRRORS` most recent) with
  :attr:`WorkerReply.lost <apomdp.service.plan_workers.WorkerReply.lost>`, and the session ships
  a full snapshot instead.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from apomdp.agent.agent import AlphaPOMDPAgent, Planner, PlanResult, PlanTask
from apomdp.beliefs.updaters import BeliefUpdater, Samples
from apomdp.learning.learners import TransitionLearner
from apomdp.learning.streams import BatchRandom
from apomdp.rewards.schemes import RewardScheme

#: How many sessions' mirrors a worker keeps (the least recently used are dropped).
MIRRORS = 256

#: A session keeps at most this many learned samples for its mirror; beyond, the mirror is
#: given up and the next re-plan ships in full (a worker that stays out of reach).
MAX_JOURNAL = 4096


@dataclass(frozen=True, eq=False)
class KeyedTask:
    """A full re-plan that also (re)builds the session's mirror in the worker.

    Attributes
    ----------
    key
        The session's id.
    position
        How many samples the session had learned at the snapshot.
    task
        The detached :class:`~apomdp.agent.agent.PlanTask`.
    """

    key: str
    position: int
    task: PlanTask


@dataclass(frozen=True, eq=False)
class PlanDelta:
    """A re-plan as the change since the mirror's: the samples learned after ``base``.

    Attributes
    ----------
    key
        The session's id.
    base, position
        The mirror's position and the snapshot's (``position - base`` samples).
    samples
        What the agent recorded, in order, after ``base``.
    belief, rng
        The belief and (a detached copy of) the random streams at the snapshot.
    """

    key: str
    base: int
    position: int
    samples: tuple[Samples, ...]
    belief: NDArray[np.float64]
    rng: BatchRandom | None


@dataclass(eq=False)
class _Mirror:
    """(worker side) A session's learner and plan as of its last re-plan here."""

    task: PlanTask
    position: int


class MirrorCache:
    """(worker side) The mirrors of the sessions this worker planned for, most recent last."""

    def __init__(self, capacity: int = MIRRORS) -> None:
        self.capacity = int(capacity)
        self._mirrors: OrderedDict[str, _Mirror] = OrderedDict()

    def __len__(self) -> int:
        return len(self._mirrors)

    def task(self, job: KeyedTask | PlanDelta) -> PlanTask | None:
        """The full task ``job`` stands for (``None``: a delta whose mirror is not here)."""
        if isinstance(job, KeyedTask):
            return job.task
        mirror = self._mirrors.get(job.key)
        if mirror is None or mirror.position != job.base:
            return None
        base = mirror.task
        counts: TransitionLearner = base.counts.copy()  # the mirror's stays as it was
        for s in job.samples:
            counts.record(s.state, s.action, s.next_state, weight=s.weight, trial=s.trial)
        return replace(base, counts=counts, belief=job.belief, rng=job.rng)

    def solved(self, job: KeyedTask | PlanDelta, task: PlanTask, result: PlanResult) -> None:
        """Make ``task``, with ``result`` as its previous plan, the mirror of ``job``'s session."""
        mirrored = replace(task, rewards=None, previous=result, rng=None)
        self._mirrors[job.key] = _Mirror(mirrored, job.position)
        self._mirrors.move_to_end(job.key)
        while len(self._mirrors) > self.capacity:
            self._mirrors.popitem(last=False)

    def forget(self, key: str) -> None:
        """Drop a session's mirror (its re-plan failed here)."""
        self._mirrors.pop(key, None)


@dataclass(eq=False)
class _Shipped:
    """(session side) What a mirror was built from: the agent's objects at the snapshot."""

    counts: TransitionLearner
    reward: RewardScheme
    planner: Planner
    updater: BeliefUpdater
    discount: float
    position: int

    @classmethod
    def of(cls, agent: AlphaPOMDPAgent, position: int) -> _Shipped:
        """What ``agent`` would build a mirror from now."""
        return cls(
            agent.counts, agent.reward, agent.planner, agent.updater, agent.discount, position
        )

    def still(self, agent: AlphaPOMDPAgent) -> bool:
        """Whether ``agent`` still has the objects the mirror was built from (the learner
        then only learned the samples noted since: a rolled-back step replaces it)."""
        return (
            self.counts is agent.counts
            and self.reward is agent.reward
            and self.planner is agent.planner
            and self.updater is agent.updater
            and self.discount == agent.discount
        )


class MirrorLink:
    """(session side) The samples a session learned, and what its worker's mirror holds.

    The session calls :meth:`learned` after each committed step, :meth:`job` (under its lock)
    to build a re-plan, :meth:`installed` when the plan came back and was installed, and
    :meth:`lost` when it did not (or the worker had no mirror).
    """

    def __init__(self, key: str) -> None:
        self.key = key
        self._journal: list[Samples] = []
        self._start = 0  # position of _journal[0]
        self._mirror: _Shipped | None = None
        self._result: PlanResult | None = None  # the plan the mirror holds as its previous
        self._shipping: _Shipped | None = None
        #: Re-plans shipped in full and as deltas.
        self.stats = {"full": 0, "delta": 0}

    @property
    def position(self) -> int:
        """How many samples the session has learned (that this link saw)."""
        return self._start + len(self._journal)

    def learned(self, samples: Samples) -> None:
        """Note the samples a committed step recorded."""
        self._journal.append(samples)
        if len(self._journal) > MAX_JOURNAL:
            self._mirror = self._result = None
            self._start = self.position
            self._journal.clear()

    def job(self, agent: AlphaPOMDPAgent, full: bool = False) -> KeyedTask | PlanDelta:
        """The re-plan of ``agent`` now: a delta when the mirror is still the agent's past
        (and not ``full``), else a full detached snapshot."""
        m = self._mirror
        position = self.position
        self._shipping = _Shipped.of(agent, position)
        if (
            not full
            and m is not None
            and m.still(agent)
            and self._result is agent.plan_result
            and m.position >= self._start
        ):
            samples = tuple(self._journal[m.position - self._start :])
            belief, rng = agent.detached()
            self.stats["delta"] += 1
            return PlanDelta(self.key, m.position, position, samples, belief, rng)
        self.stats["full"] += 1
        return KeyedTask(self.key, position, agent.plan_task(agent.snapshot(), detach=True))

    def installed(self, result: PlanResult) -> None:
        """The plan of the last :meth:`job` was installed: the mirror holds it now."""
        shipped = self._shipping
        self._shipping = None
        if shipped is None:
            return
        self._mirror, self._result = shipped, result
        drop = shipped.position - self._start
        if drop > 0:
            del self._journal[:drop]
            self._start = shipped.position

    def lost(self) -> None:
        """The last :meth:`job` was not installed, or its worker had no mirror."""
        self._shipping = None
        self._mirror = self._result = None
