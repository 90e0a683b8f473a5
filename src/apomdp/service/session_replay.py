"""Replaying a session's logs, as a mixin of :class:`~apomdp.service.session.Session`.

A restored session (and one rebuilt by an operator's undo) replays its step log through a fresh
agent: the logged actions are the truth for the transitions, the re-plans are solved at the
logged snapshots and installed after the logged steps, so that it ends with the same counts,
the same policy and the same next action as the live session had.
"""

from __future__ import annotations

import itertools
import logging
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from apomdp.agent.agent import AlphaPOMDPAgent, PlanResult
from apomdp.agent.plan_codec import decode_plan
from apomdp.errors import ValidationError
from apomdp.scenarios import Scenario
from apomdp.service.history import StepHistory
from apomdp.service.session_types import Decision
from apomdp.service.step_keys import RequestKeys
from apomdp.service.store import PlanRow, StepRow, StoreError
from apomdp.service.views import Explanation, ModelSnapshot, StepResult

logger = logging.getLogger("apomdp.service.session")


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
    _session: SessionReplay

    @property
    def observation(self) -> tuple[int, ...]:
        """The logged state as 1-based levels, in the scenario's variable order."""
        return self._session.scenario.space.state(self.row.state)

    def model(self) -> ModelSnapshot:
        """The learned model at this step's acting time.

        Valid only while the callback runs (the replay goes on afterwards).
        """
        return self._session._model_snapshot()


class SessionReplay:
    """Rebuild a session's state from its logs.

    The attributes below are the :class:`~apomdp.service.session.Session`'s own.
    """

    id: str
    agent: AlphaPOMDPAgent
    scenario: Scenario
    replay_mismatches: int
    _lock: threading.Condition
    _history: StepHistory
    _keys: RequestKeys
    _plans: int
    _plan_samples: int
    _last_snapshot: int
    _last_due: int
    _plan_kept: int

    if TYPE_CHECKING:  # provided by Session and its other parts

        @property
        def background(self) -> bool: ...
        def _advance(self, state: int, override: int | None = None) -> Decision: ...
        def _impact(self, state: int, action: int, reward: float) -> float: ...
        def _commit(self, state: int, d: Decision, at: float) -> None: ...
        def _result(self, d: Decision, version: int) -> StepResult: ...
        def _request_plan(self) -> None: ...
        def _model_snapshot(self) -> ModelSnapshot: ...

    def replay(
        self,
        steps: Sequence[StepRow],
        plans: Sequence[PlanRow],
        on_step: Callable[[ReplayedStep], None] | None = None,
        last_plan: tuple[int, bytes] | None = None,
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
        last_plan
            The session's last stored plan (``(seq, bytes)``, see
            :meth:`~apomdp.service.session_plans.BackgroundPlanning.keep_plan`): installed at
            its point instead of solving it and the plans before it, which are then not
            solved at all (their steps' suggested actions are not compared with the log).
            Ignored with ``on_step`` (whose steps must carry what the live ones did), or if
            it does not fit the logs or the scenario (logged): every plan is solved then.

        Every replayed step is appended to the history (:meth:`history`) as the live step
        was: the logged action and wall time, its reward, the entropy and the policy version
        at acting time.

        Raises
        ------
        StoreError
            If the logs are inconsistent.
        """
        with self._lock:
            kept = None if on_step is not None else self._stored_plan(plans, last_plan)
            self._replay(steps, plans, on_step, kept)

    def _stored_plan(
        self, plans: Sequence[PlanRow], last_plan: tuple[int, bytes] | None
    ) -> tuple[int, PlanResult] | None:
        """(lock held) ``last_plan`` decoded, if it fits the logs and this session."""
        if last_plan is None or not self.background or self.agent.rng is not None:
            return None
        seq, data = last_plan
        try:
            if not 1 <= seq <= len(plans):
                raise ValidationError("plan", f"is plan {seq}, but {len(plans)} are logged")
            plan = decode_plan(data)
            want = (self.scenario.n_states,)
            if plan.policy.alphas.shape[-1:] != want or plan.policy.alphas.ndim != 2:
                raise ValidationError("plan", "does not fit the scenario")
            if int(plan.policy.actions.max()) >= self.scenario.n_actions:
                raise ValidationError("plan", "does not fit the scenario's actions")
        except ValidationError as e:
            logger.warning("session %s: stored last plan not used (%s)", self.id, e.message)
            return None
        return seq, plan

    def _replay(
        self,
        steps: Sequence[StepRow],
        plans: Sequence[PlanRow],
        on_step: Callable[[ReplayedStep], None] | None = None,
        kept: tuple[int, PlanResult] | None = None,
    ) -> None:
        """(lock held) :meth:`replay`'s work."""
        events: list[tuple[int, bool, int]] = []  # (after step, is_install, plan), in order
        for j, p in enumerate(plans, start=1):
            events.append((p.snapshot, False, j))
            events.append((p.installed, True, j))
        kept_seq = 0 if kept is None else kept[0]
        trusted = 0 if kept is None else plans[kept_seq - 1].installed  # (see last_plan)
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
            if d.explanation.suggested != logged and k > trusted:
                self.replay_mismatches += 1
            if d.action != row.action:  # the logged action is the truth
                d = self._taken(d, row.state, row.action)
            self._commit(row.state, d, row.at)
            if row.key is not None:
                self._keys.remember(row.key, k)
            result = self._result(d, self.agent.policy_version)
            self._history.append(
                row.at, row.state, row.action, d.reward, d.entropy, result.policy_version,
                overridden,
            )  # fmt: skip
            if on_step is not None:
                on_step(ReplayedStep(row, result, self))
            while ei < len(events) and events[ei][0] == k:
                _, install, j = events[ei]
                if install:
                    if j < kept_seq:  # (not solved: the stored plan stands for it)
                        self.agent.install(self.agent.plan_result)
                    elif j == kept_seq:
                        assert kept is not None
                        self.agent.install(kept[1])
                        self._plan_kept = kept_seq
                    else:
                        assert pending is not None
                        self.agent.install(pending)
                    self._plans += 1
                    self._plan_samples = max(0, self._last_snapshot - 1)
                    pending = None
                else:
                    if j > kept_seq:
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
