"""What a live session shows, as a mixin of :class:`~apomdp.service.session.Session`: its
status, its history (the dashboard's data) and its learned model.

Every view is taken under the session's lock, so it is consistent with the steps; the history
copies only the asked-for steps under it and builds the records outside.
"""

from __future__ import annotations

import hashlib
import math
import threading
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from apomdp.agent.agent import AlphaPOMDPAgent
from apomdp.config.session import SessionConfig
from apomdp.config.session_setup import SessionSetup
from apomdp.learning.counts import TransitionCounts
from apomdp.learning.factored import FactoredCounts
from apomdp.priors.population import PopulationPrior
from apomdp.priors.prior_counts import MixtureCounts
from apomdp.scenarios import Scenario
from apomdp.service.events import OperatorState
from apomdp.service.history import HISTORY_PAGE, HistorySlice, StepHistory
from apomdp.service.session_types import StudyBinding
from apomdp.service.store import Membership
from apomdp.service.views import (
    Explanation,
    FactorTable,
    ModelSnapshot,
    OperatorView,
    SessionHistory,
    SessionPopulation,
    SessionStatus,
    StepRecord,
    VariableInfo,
)

FloatArray = NDArray[np.float64]


def _count(x: float) -> int | float:
    return int(x) if float(x).is_integer() else float(x)


class SessionViews:
    """A session's status, history and model.

    The attributes below are the :class:`~apomdp.service.session.Session`'s own.
    """

    id: str
    created: float
    config: SessionConfig
    setup: SessionSetup
    scenario: Scenario
    agent: AlphaPOMDPAgent
    steps: int
    study: StudyBinding | None
    operator: OperatorState
    membership: Membership | None
    prior: PopulationPrior | None
    replay_mismatches: int
    _lock: threading.Condition
    _history: StepHistory
    _planning: bool
    _true_value: FloatArray
    _prior_digest: str | None
    _top3: int
    _top_value_steps: int
    _reward_sum: float
    _plan_samples: int
    _last_state: int | None
    _last_action: int | None
    _last_explanation: Explanation | None

    if TYPE_CHECKING:  # provided by Session

        def _check_open(self) -> None: ...
        @property
        def complete(self) -> bool: ...
        def active_seconds(self) -> float: ...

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
            records=self._records(part),
            top_value_share=top_value / steps if steps else None,
            cumulative_reward=reward_sum,
            plan_age=plan_age,
            explanation=explanation,
            operator=operator,
        )

    def _records(self, part: HistorySlice) -> tuple[StepRecord, ...]:
        """The steps of ``part`` as records (built outside the lock: ``part`` is a copy)."""
        names = self.scenario.actions.names
        flat = np.frombuffer(part.state, dtype=np.int64)
        levels: list[list[int]] = self.scenario.space.levels_of(flat).tolist()
        values: list[float] = self._true_value[flat].tolist()
        return tuple(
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
