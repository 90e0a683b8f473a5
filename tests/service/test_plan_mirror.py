"""Re-plans shipped as deltas against a worker's mirror (:mod:`apomdp.service.plan_mirror`)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from apomdp.agent.agent import AlphaPOMDPAgent
from apomdp.agent.schedule import Never
from apomdp.rewards.state_value import ISVR
from apomdp.service import plan_mirror
from apomdp.service.plan_mirror import KeyedTask, MirrorCache, MirrorLink, PlanDelta
from apomdp.service.plan_workers import solve_job
from apomdp.solvers.qmdp import QMDPSolver

S, A = 6, 3


def agent_and_link() -> tuple[AlphaPOMDPAgent, MirrorLink]:
    values = np.linspace(0.0, 10.0, S)
    agent = AlphaPOMDPAgent(S, A, ISVR(values), QMDPSolver(), Never())
    agent.start(0)
    return agent, MirrorLink("s1")


def walk(agent: AlphaPOMDPAgent, link: MirrorLink, seed: int, n: int) -> None:
    """``n`` steps of a random user, each noted in ``link`` as a session notes it."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        agent.observe(int(agent.act()), int(rng.integers(S)))
        assert agent.last_samples is not None
        link.learned(agent.last_samples)


def shipped(job: KeyedTask | PlanDelta) -> KeyedTask | PlanDelta:
    """``job`` as a worker receives it."""
    back: KeyedTask | PlanDelta = pickle.loads(pickle.dumps(job))
    return back


def replan(agent: AlphaPOMDPAgent, link: MirrorLink, cache: MirrorCache) -> KeyedTask | PlanDelta:
    """One re-plan the way a session and its worker do it; returns the job shipped."""
    job = link.job(agent)
    reply = solve_job(shipped(job), cache)
    assert reply.result is not None and not reply.lost
    agent.install(reply.result)
    link.installed(agent.plan_result)
    return job


def test_a_delta_stands_for_the_full_snapshot_bit_for_bit():
    agent, link = agent_and_link()
    cache = MirrorCache()
    walk(agent, link, 1, 5)
    assert isinstance(replan(agent, link, cache), KeyedTask)  # nothing mirrored yet
    for seed in (2, 3, 4):
        walk(agent, link, seed, 4)
        job = link.job(agent)
        assert isinstance(job, PlanDelta) and len(job.samples) == 4
        assert len(pickle.dumps(job)) < len(pickle.dumps(agent.plan_task(agent.snapshot())))
        task = cache.task(shipped(job))
        assert task is not None
        full = agent.plan_task(agent.snapshot(), detach=True)
        np.testing.assert_array_equal(task.counts.counts(), agent.counts.counts())
        np.testing.assert_array_equal(task.counts.row_totals(), agent.counts.row_totals())
        np.testing.assert_array_equal(task.counts.entropy(), agent.counts.entropy())
        assert task.rewards is None and full.rewards is not None
        ours, theirs = task.run(), full.run()
        np.testing.assert_array_equal(ours.policy.alphas, theirs.policy.alphas)
        np.testing.assert_array_equal(ours.mdp.q, theirs.mdp.q)
        cache.solved(job, task, ours)
        agent.install(ours)
        link.installed(ours)
    assert link.stats == {"full": 1, "delta": 3}


def test_the_worker_refuses_a_delta_it_cannot_apply():
    agent, link = agent_and_link()
    cache = MirrorCache()
    walk(agent, link, 1, 3)
    replan(agent, link, cache)
    walk(agent, link, 2, 2)
    job = link.job(agent)
    assert isinstance(job, PlanDelta)
    wrong_base = PlanDelta(job.key, job.base + 1, job.position, job.samples, job.belief, None)
    unknown = PlanDelta("s2", job.base, job.position, job.samples, job.belief, None)
    assert cache.task(wrong_base) is None and cache.task(unknown) is None
    assert solve_job(unknown, cache).lost
    assert solve_job(job, MirrorCache()).lost  # a fresh worker has no mirror
    assert cache.task(job) is not None  # the refusals left the mirror as it was


def test_the_cache_keeps_the_most_recent_mirrors():
    cache = MirrorCache(capacity=2)
    links = {}
    for key in ("a", "b", "c"):
        agent, _ = agent_and_link()
        links[key] = link = MirrorLink(key)
        walk(agent, link, 1, 2)
        replan(agent, link, cache)
        walk(agent, link, 2, 1)
        assert isinstance(link.job(agent), PlanDelta)
    assert len(cache) == 2
    delta = PlanDelta("a", 2, 3, (), np.zeros(S), None)
    assert cache.task(delta) is None  # "a" was the least recently used


def test_a_broken_chain_ships_in_full():
    agent, link = agent_and_link()
    cache = MirrorCache()
    walk(agent, link, 1, 3)
    replan(agent, link, cache)
    # a rolled-back step replaces the learner
    cp = agent.checkpoint()
    agent.observe(int(agent.act()), 1)
    agent.restore(cp)
    assert isinstance(link.job(agent), KeyedTask)
    link.installed(agent.plan_result)  # as if it had been solved
    assert isinstance(link.job(agent), PlanDelta)
    # a plan that was not installed
    link.lost()
    assert isinstance(link.job(agent), KeyedTask)
    link.installed(agent.plan_result)
    # a plan installed from elsewhere (solved in the session's thread)
    agent.install(agent.plan_from(agent.snapshot()))
    assert isinstance(link.job(agent), KeyedTask)
    link.installed(agent.plan_result)
    # a new reward scheme
    agent.set_reward(ISVR(np.linspace(10.0, 0.0, S)))
    assert isinstance(link.job(agent), KeyedTask)
    link.installed(agent.plan_result)
    # another planner
    agent.planner = QMDPSolver(warm_start=False)
    assert isinstance(link.job(agent), KeyedTask)
    link.installed(agent.plan_result)
    assert isinstance(link.job(agent), PlanDelta)
    link.installed(agent.plan_result)
    assert isinstance(link.job(agent, full=True), KeyedTask)


def test_a_long_unshipped_journal_is_given_up(monkeypatch):
    monkeypatch.setattr(plan_mirror, "MAX_JOURNAL", 5)
    agent, link = agent_and_link()
    cache = MirrorCache()
    replan(agent, link, cache)
    walk(agent, link, 1, 5)
    assert isinstance(link.job(agent), PlanDelta)
    link.installed(agent.plan_result)
    walk(agent, link, 2, 6)  # one more than the journal keeps
    assert isinstance(link.job(agent), KeyedTask) and link.position == 11


@pytest.mark.parametrize("n", [0, 1])
def test_installing_trims_the_journal_to_what_the_mirror_lacks(n):
    agent, link = agent_and_link()
    cache = MirrorCache()
    walk(agent, link, 1, 4)
    job = link.job(agent)
    walk(agent, link, 2, n)  # learned while the re-plan ran
    reply = solve_job(shipped(job), cache)
    assert reply.result is not None
    agent.install(reply.result)
    link.installed(reply.result)
    delta = link.job(agent)
    assert isinstance(delta, PlanDelta) and (delta.base, delta.position) == (4, 4 + n)
    assert len(delta.samples) == n and len(link._journal) == n
