"""The αPOMDP loop (paper Fig. 2) for one user or a batch of independent users.

Each iteration: act on the current belief, observe the user's new state, integrate the sample
``(s, a, s')`` into the transition counts, refresh the rewards from the new estimate, and
re-solve the POMDP when the schedule says so.

:class:`AlphaPOMDPAgent` is vectorised over a leading batch of users that share the spaces and
the configuration (the experiment runner uses batches of hundreds); a single robot session is a
batch of one. Every user's trajectory is independent of the others in its batch, bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.agent.schedule import Every, ReplanSchedule
from apomdp.core.belief import PointBeliefSmoothing
from apomdp.core.exploration import ActionRule, BatchRandom, ModelShaping
from apomdp.core.learning import DEFAULT_PRIOR, TransitionCounts, TransitionLearner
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
        observations: FloatArray | None = None,
        belief: FloatArray | None = None,
    ) -> PlanResult:
        """Solve the current model, optionally warm-started from the previous result.

        ``observations`` is ``Z[s', o]`` (``None``: the state is observed exactly) and
        ``belief`` the current belief(s), which belief-tree solvers use as their root.
        """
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
        How an observed state becomes the belief handed to the policy (fully observable case).
    batch
        ``None`` for one user, ``B`` for a batch.
    observations
        ``Z[s', o]`` (shape ``(S, O)``) when the user's state is only observed through noise;
        the agent then keeps an exact belief (Eq. 1) and learns from expected counts (see
        :meth:`observe`). ``None``: states are observed exactly (the paper's setting).
    min_weight
        Expected counts below this (per step, out of 1) are dropped and the rest renormalised,
        which keeps the learned model sparse.
    learner
        The transition learner to use (e.g. built by :class:`~apomdp.core.learning.Learning`:
        forgetting, a window, a factored model); ``None``: flat counts with ``prior``.
    action_rule
        Overrides the policy's action (e.g. :class:`~apomdp.core.exploration.EpsilonGreedy`);
        ``None``: act greedily.
    rng
        Random streams, one generator per user (or one :class:`BatchRandom`), for action rules
        and reward schemes that draw (posterior sampling). User ``b`` only ever draws from its
        own stream, so batching never changes a trajectory.

    Notes
    -----
    The initial policy is solved on construction, from the prior model, as the original did.

    A reward scheme that implements :class:`~apomdp.core.exploration.ModelShaping` is planned
    (and its rewards computed) on its own model instead of the learned one: R-MAX's optimistic
    model and the oracle's true model are refreshed after every sample, a posterior sample
    only at re-plans. A scheme with ``cold_start`` is re-solved from scratch and its re-plans
    are skipped while neither its model nor its rewards changed.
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
        observations: ArrayLike | None = None,
        min_weight: float = 1e-3,
        learner: TransitionLearner | None = None,
        action_rule: ActionRule | None = None,
        rng: Sequence[np.random.Generator] | BatchRandom | None = None,
    ) -> None:
        if not 0.0 <= discount < 1.0:
            raise ValidationError("discount", f"must be in [0, 1), got {discount}")
        if observations is None:
            self.observations: FloatArray | None = None
        else:
            z = np.array(observations, dtype=np.float64)
            if z.ndim != 2 or z.shape[0] != n_states:
                raise ValidationError("observations", f"must have shape ({n_states}, O)")
            if np.any(z < 0) or np.any(np.abs(z.sum(axis=1) - 1) > 1e-9):
                raise ValidationError("observations", "rows must be distributions")
            z.setflags(write=False)
            self.observations = z
        if not 0.0 <= min_weight < 1.0:
            raise ValidationError("min_weight", f"must be in [0, 1), got {min_weight}")
        self.min_weight = float(min_weight)
        if learner is None:
            self.counts: TransitionLearner = TransitionCounts(
                n_states, n_actions, prior=prior, batch=batch
            )
        else:
            want = (batch,) if batch is not None else ()
            if (learner.n_states, learner.n_actions, learner.batch_shape) != (
                n_states,
                n_actions,
                want,
            ):
                raise ValidationError(
                    "learner",
                    f"has {learner.n_states} states, {learner.n_actions} actions and batch "
                    f"{learner.batch_shape}; expected {n_states}, {n_actions} and {want}",
                )
            self.counts = learner
        n_users = batch if batch is not None else 1
        if rng is None or isinstance(rng, BatchRandom):
            self.rng = rng
        else:
            self.rng = BatchRandom(rng)
        if self.rng is not None and self.rng.size != n_users:
            raise ValidationError("rng", f"needs {n_users} generators, got {self.rng.size}")
        if action_rule is not None and self.rng is None:
            raise ValidationError("rng", "an action rule needs random generators (one per user)")
        self.action_rule = action_rule
        self.reward = reward
        self.planner = planner
        self.schedule: ReplanSchedule = schedule if schedule is not None else Every(1)
        self.discount = float(discount)
        self.smoothing = smoothing if smoothing is not None else PointBeliefSmoothing()
        self.steps = 0
        self.policy_version = 1
        self._model: TransitionOperator = self.counts
        self._refreshed_for: tuple[TransitionLearner, Any] | None = None
        self._reward_version = 0
        self._planned: tuple[TransitionOperator, int] | None = None
        self._refresh(resample=True)
        shape = (*self.counts.batch_shape, n_states)
        self.belief: FloatArray = np.full(shape, 1.0 / n_states)
        self.plan_result: PlanResult = self._plan(self.model, self.rewards, None)
        self._planned = (self.model, self._reward_version)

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
    @property
    def _shaping(self) -> ModelShaping | None:
        return self.reward if isinstance(self.reward, ModelShaping) else None

    def _reward_matrix(self, model: TransitionOperator | None = None) -> FloatArray:
        r = self.reward.matrix(self.counts if model is None else model)
        want = (*self.batch_shape, self.n_states, self.n_actions)
        if r.shape != want:
            raise ValidationError("reward", f"produced shape {r.shape}, expected {want}")
        return r

    @property
    def model(self) -> TransitionOperator:
        """The model the agent plans on: the learned one, or the reward scheme's own."""
        return self._model if self._shaping is not None else self.counts

    def _model_for(self, counts: TransitionLearner, resample: bool) -> TransitionOperator:
        shaping = self._shaping
        if shaping is None:
            return counts
        if shaping.stochastic and not resample:
            return self._model
        return shaping.planning_model(counts, self.discount, self.rng)

    def _stale(self) -> bool:
        """Whether the counts changed (or were replaced) since the planning model was built."""
        seen = self._refreshed_for
        return (
            seen is None
            or seen[0] is not self.counts
            or not np.array_equal(seen[1], self.counts.n_samples)
        )

    def _refresh(self, resample: bool) -> None:
        """Recompute the planning model (a posterior sample only if ``resample``) and rewards."""
        if self._shaping is None:
            self._model = self.counts
            self.rewards = self._reward_matrix()
            return
        self._model = self._model_for(self.counts, resample)
        self.rewards = self._reward_matrix(self._model)
        self._refreshed_for = (self.counts, self.counts.n_samples)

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

    def _act(self, greedy: IntArray) -> IntArray:
        if self.action_rule is None:
            return greedy
        assert self.rng is not None
        return self.action_rule.choose(greedy, self.n_actions, self.rng)

    def select(self, state: ArrayLike) -> IntArray:
        """Action(s) for observed flat state(s) (no learning happens here).

        With an action rule, each call consumes the users' random streams.
        """
        return self._act(self.policy.action(self.belief_for(state)))

    def select_for_belief(self, belief: ArrayLike) -> IntArray:
        """Action(s) for an explicit belief ``batch + (S,)``."""
        return self._act(self.policy.action(belief))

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
        self._after_sample()
        if replan and self.schedule.due(self.steps):
            self.replan()
            return True
        return False

    def _after_sample(self) -> None:
        shaping = self._shaping
        if shaping is None:
            self.rewards = self._reward_matrix()
        elif not shaping.stochastic:
            self._refresh(resample=False)

    def set_reward(self, reward: RewardScheme) -> None:
        """Replace the reward scheme (e.g. new value functions) and refresh the rewards.

        The policy is not re-solved here; the next scheduled re-plan uses the new rewards
        (a posterior-sampling scheme keeps its current sample until then).
        """
        had_sample = self._shaping is not None and self._model is not self.counts
        self.reward = reward
        self._reward_version += 1
        shaping = self._shaping
        if shaping is not None and shaping.stochastic and had_sample:
            self.rewards = self._reward_matrix(self._model)
        else:
            self._refresh(resample=True)

    def replan_due(self) -> bool:
        """Whether the schedule asks for a re-plan after the samples integrated so far."""
        return self.steps > 0 and self.schedule.due(self.steps)

    def snapshot(self) -> tuple[TransitionLearner, FloatArray, PlanResult]:
        """A consistent copy of what planning needs (counts, rewards, current plan).

        Plan from it elsewhere (e.g. a background thread) with :meth:`plan_from` and hand the
        result to :meth:`install`; the live agent keeps learning meanwhile.
        """
        return self.counts.copy(), self.rewards.copy(), self.plan_result

    def plan_from(self, snapshot: tuple[TransitionLearner, FloatArray, PlanResult]) -> PlanResult:
        """Solve a snapshot taken by :meth:`snapshot` (does not touch the agent)."""
        counts, rewards, previous = snapshot
        if self._shaping is None:
            return self._plan(counts, rewards, previous)
        model = self._model_for(counts, resample=True)
        return self._plan(model, self._reward_matrix(model), previous)

    def _plan(
        self, model: TransitionOperator, rewards: FloatArray, previous: PlanResult | None
    ) -> PlanResult:
        shaping = self._shaping
        if shaping is not None and shaping.cold_start:
            previous = None
        if self.observations is None:
            return self.planner.plan(model, rewards, self.discount, previous)
        return self.planner.plan(
            model, rewards, self.discount, previous, self.observations, self.belief
        )

    def install(self, result: PlanResult) -> None:
        """Make ``result`` the acting policy (an atomic reference swap) and bump the version."""
        self.plan_result = result
        self.policy_version += 1

    def replan(self) -> None:
        """Re-solve the current model now (warm-started from the current solution).

        A stochastic planning model (posterior sampling) is re-drawn first; a cold-start
        scheme whose model and rewards did not change since its last plan is not re-solved.
        """
        shaping = self._shaping
        if shaping is not None and (shaping.stochastic or self._stale()):
            self._refresh(resample=True)  # re-draw a sample, or rebuild from the counts
        key = (self.model, self._reward_version)
        if (
            shaping is not None
            and shaping.cold_start
            and self._planned is not None
            and self._planned[0] is key[0]
            and self._planned[1] == key[1]
        ):
            return
        self.install(self._plan(self.model, self.rewards, self.plan_result))
        self._planned = key

    # ---------------------------------------------------- partial observability
    def _z_column(self, observation: ArrayLike) -> FloatArray:
        z = self.observations
        if z is None:
            raise ValidationError("observations", "this agent observes states exactly")
        o = np.asarray(observation, dtype=np.int64)
        if o.shape != self.batch_shape or (o.size and (o.min() < 0 or o.max() >= z.shape[1])):
            raise ValidationError("observation", f"must be in 0..{z.shape[1] - 1}")
        return np.asarray(np.moveaxis(z[:, o], 0, -1), dtype=np.float64)  # batch + (S,)

    def start(self, observation: ArrayLike) -> None:
        """Set the belief from a first observation (uniform prior over states)."""
        lik = self._z_column(observation)
        norm = lik.sum(axis=-1, keepdims=True)
        self.belief = np.asarray(lik / norm, dtype=np.float64)

    def act(self) -> IntArray:
        """Action(s) for the current belief(s)."""
        return self._act(self.policy.action(self.belief))

    def expected_reward(self, action: ArrayLike) -> FloatArray:
        """``sum_s b(s) R(s, a)`` under the current belief."""
        a = np.asarray(action, dtype=np.int64)
        r_a = np.take_along_axis(self.rewards, a[..., None, None], axis=-1)[..., 0]
        return np.asarray((self.belief * r_a).sum(axis=-1), dtype=np.float64)

    def observe(self, action: ArrayLike, observation: ArrayLike, replan: bool = True) -> bool:
        """Bayes update after ``action`` and ``observation``, learning from expected counts.

        The pair posterior ``P(s, s' | b, a, o) ∝ b(s) T(s'|s,a) Z(s', o)`` (under the current
        learned ``T``) is added to the counts as fractional samples instead of pretending the
        most likely state is the true one; its marginal over ``s'`` is the new belief (Eq. 1).

        Returns
        -------
        bool
            Whether a re-plan happened.
        """
        a = np.asarray(action, dtype=np.int64)
        if a.shape != self.batch_shape or (a.size and (a.min() < 0 or a.max() >= self.n_actions)):
            raise ValidationError("action", f"must be in 0..{self.n_actions - 1}")
        lik = self._z_column(observation)
        n = self.n_states
        rows = self.counts.policy_matrix(np.broadcast_to(a[..., None], (*self.batch_shape, n)))
        joint = self.belief[..., :, None] * rows * lik[..., None, :]
        norm = joint.sum(axis=(-1, -2))
        if np.any(norm <= 0):
            raise ValidationError("observation", "has probability zero under the current belief")
        joint = joint / norm[..., None, None]
        flat = joint.reshape(-1, n * n)
        keep = flat >= self.min_weight
        keep[np.arange(flat.shape[0]), flat.argmax(axis=1)] = True
        kept = np.where(keep, flat, 0.0)
        kept /= kept.sum(axis=1, keepdims=True)
        trial, cell = np.nonzero(keep)
        acts = np.broadcast_to(a, self.batch_shape).reshape(-1)[trial]
        self.counts.record(
            cell // n,
            acts,
            cell % n,
            weight=kept[trial, cell],
            trial=trial if self.batch_shape else None,
        )
        self.belief = np.asarray(joint.sum(axis=-2), dtype=np.float64)
        self.steps += 1
        self._after_sample()
        if replan and self.schedule.due(self.steps):
            self.replan()
            return True
        return False
