"""The αPOMDP loop (paper Fig. 2) for one user or a batch of independent users.

Each iteration: act on the current belief, observe the user's new state, integrate the sample
``(s, a, s')`` into the transition counts, refresh the rewards from the new estimate, and
re-solve the POMDP when the schedule says so.

:class:`AlphaPOMDPAgent` is vectorised over a leading batch of users that share the spaces and
the configuration (the experiment runner uses batches of hundreds); a single robot session is a
batch of one. Every user's trajectory is independent of the others in its batch, bit for bit.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.agent.schedule import Every, ReplanSchedule
from apomdp.core.belief import PointBeliefSmoothing
from apomdp.core.learning import DEFAULT_PRIOR, TransitionCounts
from apomdp.core.policy import AlphaVectorPolicy
from apomdp.core.rewards import RewardScheme
from apomdp.core.transitions import TransitionOperator
from apomdp.errors import ValidationError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class PlanResult(Protocol):
    """What a planner returns: at least the policy (plus solver-specific diagnostics)."""

    @property
    def policy(self) -> AlphaVectorPolicy:
        """The new policy."""
        ...


class Planner(Protocol):
    """A POMDP solver usable inside the loop (QMDP, SARSOP, ...)."""

    def plan(
        self,
        transitions: TransitionOperator,
        rewards: ArrayLike,
        discount: float,
        previous: Any = None,
    ) -> PlanResult:
        """Solve the current model, optionally warm-started from the previous result."""
        ...


class AlphaPOMDPAgent:
    """αPOMDP decision maker for ``B`` users (or one).

    Parameters
    ----------
    n_states, n_actions
        Sizes of the flat state and action spaces.
    reward
        The reward scheme (e.g. :func:`~apomdp.core.rewards.ISVR`); its arrays carry the same
        batch shape as the agent.
    planner
        The solver, e.g. :class:`~apomdp.solvers.qmdp.QMDPSolver`.
    schedule
        When to re-plan (:class:`~apomdp.agent.schedule.Every`, ``Never``, ``Growing``).
    discount
        ``gamma`` (paper: 0.95).
    prior
        Pseudo-count per transition cell (paper: 1e-3).
    smoothing
        How an observed state becomes the belief handed to the policy.
    batch
        ``None`` for one user, ``B`` for a batch.

    Notes
    -----
    The initial policy is solved on construction, from the prior model, as the original did.
    """

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        reward: RewardScheme,
        planner: Planner,
        schedule: ReplanSchedule | None = None,
        discount: float = 0.95,
        prior: float = DEFAULT_PRIOR,
        smoothing: PointBeliefSmoothing | None = None,
        batch: int | None = None,
    ) -> None:
        if not 0.0 <= discount < 1.0:
            raise ValidationError("discount", f"must be in [0, 1), got {discount}")
        self.counts = TransitionCounts(n_states, n_actions, prior=prior, batch=batch)
        self.reward = reward
        self.planner = planner
        self.schedule: ReplanSchedule = schedule if schedule is not None else Every(1)
        self.discount = float(discount)
        self.smoothing = smoothing if smoothing is not None else PointBeliefSmoothing()
        self.steps = 0
        self.policy_version = 1
        self.rewards = self._reward_matrix()
        self.plan_result: PlanResult = self.planner.plan(self.counts, self.rewards, self.discount)

    # -------------------------------------------------------------- properties
    @property
    def n_states(self) -> int:
        """Number of flat states."""
        return self.counts.n_states

    @property
    def n_actions(self) -> int:
        """Number of actions."""
        return self.counts.n_actions

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """``()`` or ``(B,)``."""
        return self.counts.batch_shape

    @property
    def policy(self) -> AlphaVectorPolicy:
        """The policy currently used to act."""
        return self.plan_result.policy

    # ------------------------------------------------------------------ loop
    def _reward_matrix(self) -> FloatArray:
        r = self.reward.matrix(self.counts)
        want = (*self.batch_shape, self.n_states, self.n_actions)
        if r.shape != want:
            raise ValidationError("reward", f"produced shape {r.shape}, expected {want}")
        return r

    def _check_states(self, state: ArrayLike, name: str) -> IntArray:
        s = np.asarray(state, dtype=np.int64)
        if s.shape != self.batch_shape:
            raise ValidationError(name, f"must have shape {self.batch_shape}, got {s.shape}")
        if s.size and (s.min() < 0 or s.max() >= self.n_states):
            raise ValidationError(name, f"must be in 0..{self.n_states - 1}")
        return s

    def belief_for(self, state: ArrayLike) -> FloatArray:
        """The smoothed belief the policy sees when ``state`` is observed."""
        s = self._check_states(state, "state")
        return self.smoothing.belief(s, self.n_states)

    def select(self, state: ArrayLike) -> IntArray:
        """Action(s) for observed flat state(s) (no learning happens here)."""
        return self.policy.action(self.belief_for(state))

    def select_for_belief(self, belief: ArrayLike) -> IntArray:
        """Action(s) for an explicit belief ``batch + (S,)``."""
        return self.policy.action(belief)

    def reward_of(self, state: ArrayLike, action: ArrayLike) -> FloatArray:
        """Current model reward ``R(s, a)`` (what the paper's ``R_c`` accumulates)."""
        s = self._check_states(state, "state")
        a = np.asarray(action, dtype=np.int64)
        return np.asarray(
            np.take_along_axis(
                np.take_along_axis(self.rewards, s[..., None, None], axis=-2)[..., 0, :],
                a[..., None],
                axis=-1,
            )[..., 0]
        )

    def integrate(
        self, state: ArrayLike, action: ArrayLike, next_state: ArrayLike, replan: bool = True
    ) -> bool:
        """Learn from ``(s, a, s')`` for every user, refresh rewards, re-plan if due.

        Parameters
        ----------
        state, action, next_state
            Flat indices, shape ``batch``.
        replan
            Set to false to skip a due re-plan (e.g. after the last step of a simulation).

        Returns
        -------
        bool
            Whether a re-plan happened.
        """
        s = self._check_states(state, "state")
        s2 = self._check_states(next_state, "next_state")
        a = np.asarray(action, dtype=np.int64)
        if a.shape != self.batch_shape or (a.size and (a.min() < 0 or a.max() >= self.n_actions)):
            raise ValidationError("action", f"must be in 0..{self.n_actions - 1}")
        self.counts.record(s, a, s2)
        self.steps += 1
        self.rewards = self._reward_matrix()
        if replan and self.schedule.due(self.steps):
            self.replan()
            return True
        return False

    def set_reward(self, reward: RewardScheme) -> None:
        """Replace the reward scheme (e.g. new value functions) and refresh the rewards.

        The policy is not re-solved here; the next scheduled re-plan uses the new rewards.
        """
        self.reward = reward
        self.rewards = self._reward_matrix()

    def replan_due(self) -> bool:
        """Whether the schedule asks for a re-plan after the samples integrated so far."""
        return self.steps > 0 and self.schedule.due(self.steps)

    def snapshot(self) -> tuple[TransitionCounts, FloatArray, PlanResult]:
        """A consistent copy of what planning needs (counts, rewards, current plan).

        Plan from it elsewhere (e.g. a background thread) with :meth:`plan_from` and hand the
        result to :meth:`install`; the live agent keeps learning meanwhile.
        """
        return self.counts.copy(), self.rewards.copy(), self.plan_result

    def plan_from(self, snapshot: tuple[TransitionCounts, FloatArray, PlanResult]) -> PlanResult:
        """Solve a snapshot taken by :meth:`snapshot` (does not touch the agent)."""
        counts, rewards, previous = snapshot
        return self.planner.plan(counts, rewards, self.discount, previous)

    def install(self, result: PlanResult) -> None:
        """Make ``result`` the acting policy (an atomic reference swap) and bump the version."""
        self.plan_result = result
        self.policy_version += 1

    def replan(self) -> None:
        """Re-solve the current model now (warm-started from the current solution)."""
        self.install(self.planner.plan(self.counts, self.rewards, self.discount, self.plan_result))
