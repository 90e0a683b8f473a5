"""Belief updaters: how an observation of the user becomes the belief the policy acts on.

The αPOMDP loop (paper Fig. 2) observes the user after every action. What it learns from that
observation and which belief it hands to the policy depends on how the user is observed; an
updater holds exactly that, so the agent has one loop for every case (the shape of POMDPs.jl's
``Updater``):

- :class:`ExactObservation` (the paper): the observation *is* the user's state. The transition
  ``(previous state, action, state)`` is learned with weight 1, and the policy sees the
  original code's smoothed point belief (:class:`~apomdp.beliefs.bayes.PointBeliefSmoothing`).
- :class:`NoisyObservation`: the user's state is read through ``Z[a, s', o] = P(o | s', a)``.
  The belief is the exact Bayes posterior (Eq. 1) under the learned model, and the model
  learns the pair posterior ``P(s, s' | b, a, o) ∝ b(s) T(s'|s,a) Z(o|s',a)`` as fractional
  (expected) counts instead of pretending the most likely state is the true one.

Arrays carry the agent's batch shape ``batch`` (``()`` or ``(B,)``): observations ``batch``,
beliefs ``batch + (S,)``, rewards ``batch + (S, A)``. An update returns the new belief and the
samples to record, so the agent stays the only place that touches the learner.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.beliefs.bayes import PointBeliefSmoothing
from apomdp.errors import ValidationError
from apomdp.problem.transitions import TransitionOperator, check_stochastic

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class Samples:
    """Transition samples to record: flat ``(s, a, s')`` with weights.

    ``trial`` names each sample's learner of a batch (``None``: one sample per learner, in
    batch order, or the single learner's).
    """

    state: IntArray
    action: IntArray
    next_state: IntArray
    weight: FloatArray | float = 1.0
    trial: IntArray | None = None


@dataclass(frozen=True, eq=False)
class BeliefStep:
    """What an update produces: the new belief ``batch + (S,)`` and the samples learned."""

    belief: FloatArray
    samples: Samples


class BeliefUpdater(Protocol):
    """Turns observations into beliefs and learned samples (see the module notes)."""

    @property
    def observations(self) -> FloatArray | None:
        """``Z[a, s', o]`` handed to the planner, or ``None`` when states are observed exactly."""
        ...

    def check(self, observation: ArrayLike, batch_shape: tuple[int, ...]) -> IntArray:
        """The observation(s) as indices, or a :class:`ValidationError` naming ``observation``."""
        ...

    def start(self, observation: IntArray, n_states: int) -> FloatArray:
        """The belief after the first observation (before any action)."""
        ...

    def update(
        self,
        model: TransitionOperator,
        belief: FloatArray,
        previous: IntArray,
        action: IntArray,
        observation: IntArray,
    ) -> BeliefStep:
        """The belief after ``action`` and ``observation``, and the samples to learn.

        ``previous`` is the observation before ``action``; ``model`` the learned ``T``.
        """
        ...

    def expected_reward(
        self, rewards: FloatArray, belief: FloatArray, observation: IntArray, action: IntArray
    ) -> FloatArray:
        """The model reward of ``action`` at acting time (what the paper's ``R_c`` sums)."""
        ...


def _indices(observation: ArrayLike, batch_shape: tuple[int, ...], n: int) -> IntArray:
    o = np.asarray(observation, dtype=np.int64)
    if o.shape != batch_shape:
        raise ValidationError("observation", f"must have shape {batch_shape}, got {o.shape}")
    if o.size and (o.min() < 0 or o.max() >= n):
        raise ValidationError("observation", f"must be in 0..{n - 1}")
    return o


def _take(rewards: FloatArray, state: IntArray, action: IntArray) -> FloatArray:
    """``R[..., s, a]`` at per-user ``state`` and ``action`` (shape ``batch``)."""
    if rewards.ndim == 2:  # one user
        return np.asarray(rewards[int(state), int(action)])
    row = np.take_along_axis(rewards, state[..., None, None], axis=-2)[..., 0, :]
    return np.asarray(np.take_along_axis(row, action[..., None], axis=-1)[..., 0])


@dataclass(frozen=True)
class ExactObservation:
    """The paper's setting: the observation is the user's flat state.

    Parameters
    ----------
    n_states
        ``S`` (observations are ``0..S-1``).
    smoothing
        How the observed state becomes the policy's belief (the original: mass 1000 on it,
        1/1000 on every other state, normalised).
    """

    n_states: int
    smoothing: PointBeliefSmoothing = field(default_factory=PointBeliefSmoothing)

    @property
    def observations(self) -> None:
        """States are observed exactly: planners get no observation model."""
        return None

    def check(self, observation: ArrayLike, batch_shape: tuple[int, ...]) -> IntArray:
        """Flat states in ``0..S-1``."""
        return _indices(observation, batch_shape, self.n_states)

    def start(self, observation: IntArray, n_states: int) -> FloatArray:
        """The smoothed point belief on the observed state."""
        return self.smoothing.belief(observation, n_states)

    def update(
        self,
        model: TransitionOperator,
        belief: FloatArray,
        previous: IntArray,
        action: IntArray,
        observation: IntArray,
    ) -> BeliefStep:
        """Learn ``(previous, action, observation)`` with weight 1; point belief on the state."""
        return BeliefStep(
            self.smoothing.belief(observation, model.n_states),
            Samples(previous, action, observation),
        )

    def expected_reward(
        self, rewards: FloatArray, belief: FloatArray, observation: IntArray, action: IntArray
    ) -> FloatArray:
        """``R(s, a)`` at the observed state."""
        return _take(rewards, observation, action)


@dataclass(frozen=True, eq=False)
class NoisyObservation:
    """The user's state is read through an observation model ``Z[a, s', o]``.

    Parameters
    ----------
    observation_model
        ``Z[a, s', o] = P(o | s', a)``, shape ``(A, S, O)``, rows distributions.
    min_weight
        Pair-posterior cells below this (per step, out of 1) are dropped and the rest
        renormalised, which keeps the learned model sparse; the most likely cell is always kept.

    Notes
    -----
    The first observation comes before any action; it is read through ``Z[0]`` (for the
    sensors here, which do not depend on the action, every ``Z[a]`` is the same matrix).
    """

    observation_model: FloatArray
    min_weight: float = 1e-3

    def __post_init__(self) -> None:
        z = np.array(self.observation_model, dtype=np.float64)
        if z.ndim != 3:
            raise ValidationError("observations", f"must have shape (A, S, O), got {z.shape}")
        check_stochastic(z, "observations")
        if not 0.0 <= self.min_weight < 1.0:
            raise ValidationError("min_weight", f"must be in [0, 1), got {self.min_weight}")
        z.setflags(write=False)
        object.__setattr__(self, "observation_model", z)

    @property
    def observations(self) -> FloatArray:
        """``Z[a, s', o]``."""
        return self.observation_model

    def check(self, observation: ArrayLike, batch_shape: tuple[int, ...]) -> IntArray:
        """Observation indices in ``0..O-1``."""
        return _indices(observation, batch_shape, self.observation_model.shape[2])

    def _likelihood(self, action: IntArray, observation: IntArray) -> FloatArray:
        """``Z[a, :, o]`` per user, ``batch + (S,)``."""
        z = self.observation_model
        return np.asarray(z[action, :, observation], dtype=np.float64)

    def start(self, observation: IntArray, n_states: int) -> FloatArray:
        """The posterior of a uniform prior after the first observation."""
        if self.observation_model.shape[1] != n_states:
            raise ValidationError("observations", f"must cover {n_states} states")
        lik = self._likelihood(np.zeros_like(observation), observation)
        return np.asarray(lik / lik.sum(axis=-1, keepdims=True), dtype=np.float64)

    def update(
        self,
        model: TransitionOperator,
        belief: FloatArray,
        previous: IntArray,
        action: IntArray,
        observation: IntArray,
    ) -> BeliefStep:
        """Bayes update (Eq. 1) and the pair posterior as expected counts."""
        batch = action.shape
        n = model.n_states
        lik = self._likelihood(action, observation)
        rows = model.policy_matrix(np.broadcast_to(action[..., None], (*batch, n)))
        joint = belief[..., :, None] * rows * lik[..., None, :]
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
        acts = np.broadcast_to(action, batch).reshape(-1)[trial]
        samples = Samples(cell // n, acts, cell % n, kept[trial, cell], trial if batch else None)
        return BeliefStep(np.asarray(joint.sum(axis=-2), dtype=np.float64), samples)

    def expected_reward(
        self, rewards: FloatArray, belief: FloatArray, observation: IntArray, action: IntArray
    ) -> FloatArray:
        """``sum_s b(s) R(s, a)`` under the current belief."""
        r_a = np.take_along_axis(rewards, action[..., None, None], axis=-1)[..., 0]
        return np.asarray((belief * r_a).sum(axis=-1), dtype=np.float64)
