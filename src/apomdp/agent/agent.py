"""The αPOMDP loop (paper Fig. 2) for one user or a batch of independent users.

One loop for every way of observing the user::

    agent.start(first_observation)
    while ...:
        action = agent.act()                     # the policy's action for the current belief
        ...                                       # the user reacts
        agent.observe(action, observation)        # learn, refresh the rewards, re-plan if due

``observe`` hands the observation to the agent's belief updater
(:mod:`apomdp.beliefs.updaters`): with the paper's exact observation it learns the sample
``(s, a, s')`` and the policy sees the smoothed point belief on ``s'``; with a noisy
observation it learns the pair posterior as expected counts and keeps the exact belief. Then
the rewards are refreshed from the new estimate and the POMDP is re-solved when the schedule
says so.

:class:`AlphaPOMDPAgent` is vectorised over a leading batch of users that share the spaces and
the configuration (the experiment runner uses batches of hundreds); a single robot session is a
batch of one. Every user's trajectory is independent of the others in its batch, bit for bit.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.agent.checkpoint import _STEP_STATE
from apomdp.agent.checkpoint import AgentCheckpoint as AgentCheckpoint
from apomdp.agent.planning import Planner as Planner
from apomdp.agent.planning import PlanResult as PlanResult
from apomdp.agent.planning import PlanTask as PlanTask
from apomdp.agent.planning import _reward_matrix, _solve
from apomdp.agent.schedule import Every, ReplanSchedule
from apomdp.beliefs.updaters import BeliefUpdater, ExactObservation, Samples
from apomdp.errors import ValidationError
from apomdp.learning.counts import DEFAULT_PRIOR, TransitionCounts
from apomdp.learning.learners import TransitionLearner
from apomdp.learning.streams import BatchRandom
from apomdp.policies.alpha_vectors import AlphaVectorPolicy
from apomdp.problem.transitions import TransitionOperator
from apomdp.rewards.schemes import ActionRule, ModelShaping, RewardScheme

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class AlphaPOMDPAgent:
    """αPOMDP decision maker for ``B`` users (or one).

    Parameters
    ----------
    n_states, n_actions
        Sizes of the flat state and action spaces.
    reward
        The reward scheme (e.g. :func:`~apomdp.rewards.state_value.ISVR`); its arrays carry the same
        batch shape as the agent.
    planner
        The solver, e.g. :class:`~apomdp.solvers.qmdp.QMDPSolver`.
    schedule
        When to re-plan (:class:`~apomdp.agent.schedule.Every`, ``Never``, ``Growing``).
    discount
        ``gamma`` (paper: 0.95).
    updater
        How observations become beliefs and learned samples (:mod:`apomdp.beliefs.updaters`);
        default: the paper's exact observation with the original's smoothing.
    learner
        The transition learner (e.g. built by :class:`~apomdp.learning.learners.Learning`:
        forgetting, a window, a factored model); default: flat counts with ``prior``.
    prior
        Pseudo-count per cell of the default learner (paper: 1e-3); give it to the learner
        instead when you pass one.
    batch
        ``None`` for one user, ``B`` for a batch.
    action_rule
        Overrides the policy's action (e.g. :class:`~apomdp.exploration.schemes.EpsilonGreedy`);
        ``None``: act greedily.
    rng
        Random streams, one generator per user (or one :class:`BatchRandom`), for action rules
        and reward schemes that draw (posterior sampling). User ``b`` only ever draws from its
        own stream, so batching never changes a trajectory.

    Notes
    -----
    The initial policy is solved on construction, from the prior model (the original did so);
    the belief is uniform until :meth:`start`.

    A reward scheme that implements :class:`~apomdp.rewards.schemes.ModelShaping` is planned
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
        *,
        updater: BeliefUpdater | None = None,
        learner: TransitionLearner | None = None,
        prior: float | None = None,
        batch: int | None = None,
        action_rule: ActionRule | None = None,
        rng: Sequence[np.random.Generator] | BatchRandom | None = None,
    ) -> None:
        if not 0.0 <= discount < 1.0:
            raise ValidationError("discount", f"must be in [0, 1), got {discount}")
        if learner is None:
            self.counts: TransitionLearner = TransitionCounts(
                n_states, n_actions, prior=DEFAULT_PRIOR if prior is None else prior, batch=batch
            )
        else:
            if prior is not None:
                raise ValidationError("prior", "give the prior to the learner you pass")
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
        self.updater: BeliefUpdater = updater if updater is not None else ExactObservation(n_states)
        self.action_rule = action_rule
        self.reward = reward
        self._shaping_of: tuple[RewardScheme, ModelShaping | None] | None = None
        self.planner = planner
        self.schedule: ReplanSchedule = schedule if schedule is not None else Every(1)
        self.discount = float(discount)
        self.steps = 0
        #: The samples the last :meth:`observe` recorded (``None`` before the first).
        self.last_samples: Samples | None = None
        self.policy_version = 1
        self._model: TransitionOperator = self.counts
        self._refreshed_for: tuple[TransitionLearner, Any] | None = None
        self._reward_version = 0
        self._planned: tuple[TransitionOperator, int] | None = None
        self._refresh(resample=True)
        shape = (*self.counts.batch_shape, n_states)
        self.belief: FloatArray = np.full(shape, 1.0 / n_states)
        self.observation: IntArray | None = None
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

    @property
    def model(self) -> TransitionOperator:
        """The model the agent plans on: the learned one, or the reward scheme's own."""
        return self._model if self._shaping is not None else self.counts

    @property
    def _shaping(self) -> ModelShaping | None:
        # The protocol check is slow (it inspects the class): cached per reward object.
        seen = self._shaping_of
        if seen is None or seen[0] is not self.reward:
            shaping = self.reward if isinstance(self.reward, ModelShaping) else None
            seen = self._shaping_of = (self.reward, shaping)
        return seen[1]

    # ------------------------------------------------------------------ loop
    def start(self, observation: ArrayLike) -> None:
        """Take the first observation (before any action): it sets the belief, nothing is
        learned. Shape ``batch``; for exact observation a flat state."""
        o = self.updater.check(observation, self.batch_shape)
        self.belief = self.updater.start(o, self.n_states)
        self.observation = o

    def act(self) -> IntArray:
        """Action(s) for the current belief(s) (no learning happens here).

        With an action rule, each call consumes the users' random streams.
        """
        greedy = self.policy.action(self.belief)
        if self.action_rule is None:
            return greedy
        assert self.rng is not None
        return self.action_rule.choose(greedy, self.n_actions, self.rng)

    def act_explained(self) -> tuple[int, FloatArray]:
        """One user's :meth:`act`, and the value ``Q(b, a)`` of every action at the belief
        (:meth:`AlphaVectorPolicy.action_values`), the policy's vectors scored once when it has
        one vector per action (QMDP) and no action rule draws.

        Raises
        ------
        ValidationError
            For a batch of users.
        """
        policy = self.policy
        values = policy.action_values(self.belief, self.n_actions)
        if self.action_rule is None and policy.one_per_action(self.n_actions):
            return int(np.argmax(values)), values  # the greedy vector's action, same tie-break
        return int(self.act()), values

    def reward_of(self, action: ArrayLike) -> FloatArray:
        """The model reward of ``action`` now (what the paper's ``R_c`` accumulates): ``R(s, a)``
        at the observed state, or its expectation under the belief for a noisy observation."""
        if self.observation is None:
            raise ValidationError("observation", "none yet: call start() first")
        a = self._check_actions(action)
        return self.updater.expected_reward(self.rewards, self.belief, self.observation, a)

    def observe(self, action: ArrayLike, observation: ArrayLike, replan: bool = True) -> bool:
        """Learn from ``action`` and the observation that followed, refresh, re-plan if due.

        Parameters
        ----------
        action
            The action(s) taken, shape ``batch``.
        observation
            What was observed next, shape ``batch`` (a flat state for exact observation).
        replan
            Set to false to skip a due re-plan (e.g. after the last step of a simulation, or
            when the caller re-plans in the background).

        Returns
        -------
        bool
            Whether a re-plan happened.
        """
        if self.observation is None:
            raise ValidationError("observation", "none yet: call start() first")
        a = self._check_actions(action)
        o = self.updater.check(observation, self.batch_shape)
        step = self.updater.update(self.counts, self.belief, self.observation, a, o)
        s = step.samples
        self.counts.record(s.state, s.action, s.next_state, weight=s.weight, trial=s.trial)
        self.last_samples = s
        self.belief = step.belief
        self.observation = o
        self.steps += 1
        self._after_sample()
        if replan and self.schedule.due(self.steps):
            self.replan()
            return True
        return False

    def _check_actions(self, action: ArrayLike) -> IntArray:
        given: object = action
        if type(given) is int and not self.batch_shape:  # one user's action (a session)
            if not 0 <= given < self.n_actions:
                raise ValidationError("action", f"must be in 0..{self.n_actions - 1}")
            return np.asarray(given, dtype=np.int64)
        a = np.asarray(action, dtype=np.int64)
        if a.shape != self.batch_shape or (a.size and (a.min() < 0 or a.max() >= self.n_actions)):
            raise ValidationError("action", f"must be in 0..{self.n_actions - 1}")
        return a

    # --------------------------------------------------------------- rewards
    def _reward_matrix(self, model: TransitionOperator | None = None) -> FloatArray:
        want = (*self.batch_shape, self.n_states, self.n_actions)
        return _reward_matrix(self.reward, self.counts if model is None else model, want)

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

    # -------------------------------------------------------------- planning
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
        """Solve a snapshot taken by :meth:`snapshot` (does not touch the agent).

        A strategy that draws when planning (posterior sampling) draws from the agent's
        random streams here.
        """
        return self.plan_task(snapshot).run()

    def plan_task(
        self, snapshot: tuple[TransitionLearner, FloatArray, PlanResult], detach: bool = False
    ) -> PlanTask:
        """What :meth:`plan_from` solves, as one object (see :class:`PlanTask`).

        Parameters
        ----------
        snapshot
            Taken by :meth:`snapshot`.
        detach
            Give the task copies of the random streams and of the belief, so that it can be
            pickled and solved elsewhere (a worker process) while the agent goes on; the
            task's streams then hold the advanced position after :meth:`PlanTask.run`.
            Otherwise the task draws from the agent's own streams (as :meth:`plan_from`).
        """
        counts, rewards, previous = snapshot
        rng = self.rng
        belief = self.belief
        if detach:
            belief, rng = self.detached()
        return PlanTask(
            counts,
            rewards,
            previous,
            self.reward,
            self.planner,
            self.discount,
            self.updater.observations,
            belief,
            rng,
            (*self.batch_shape, self.n_states, self.n_actions),
        )

    def detached(self) -> tuple[FloatArray, BatchRandom | None]:
        """Copies of the belief and of the random streams (what a detached task carries)."""
        return self.belief.copy(), copy.deepcopy(self.rng)

    def _plan(
        self, model: TransitionOperator, rewards: FloatArray, previous: PlanResult | None
    ) -> PlanResult:
        return _solve(
            self.planner,
            self._shaping,
            model,
            rewards,
            self.discount,
            previous,
            self.updater.observations,
            self.belief,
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

    # ------------------------------------------------------------ rollback
    def checkpoint(self, streams: bool = True) -> AgentCheckpoint:
        """Save everything the next steps may change (see :meth:`restore`).

        Parameters
        ----------
        streams
            Also save the random streams' position. Leave it out when another thread (a
            background re-plan) draws from them: rewinding would replay its draws.
        """
        saved = streams and self.rng is not None
        return AgentCheckpoint(
            {k: getattr(self, k) for k in _STEP_STATE},
            self.counts.copy(),
            self.rng.state() if saved and self.rng is not None else None,
        )

    def restore(self, checkpoint: AgentCheckpoint) -> None:
        """Return to a :meth:`checkpoint`: counts, rewards, belief, policy and streams.

        Attributes are put back one by one (each a reference swap), so a background solve
        reading the agent meanwhile never sees a half-emptied object. The checkpoint's copy of
        the learner becomes the agent's: restore a checkpoint once.
        """
        for key, value in checkpoint.state.items():
            setattr(self, key, value)
        self.counts = checkpoint.counts
        if checkpoint.streams is not None and self.rng is not None:
            self.rng.set_state(checkpoint.streams)
