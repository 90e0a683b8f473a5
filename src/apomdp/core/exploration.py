"""Exploration strategies beyond the paper, as reward schemes with small hooks.

SVR (Eq. 8) is potential-based shaping: ``sum_t gamma^t (V(s_{t+1}) - V(s_t))`` telescopes, so
``Q_SVR(s, a) = (1 - gamma) Q_{r=V(s')}(s, a) - V(s)`` and SVR's optimal policy is that of the
reward ``V(s')``. A bonus ``b`` added to the SVR reward is therefore worth ``b / (1 - gamma)``
in *V units* (points of ``V``): ISVR's one-bit entropy bonus is worth 20 points of ``V`` at
``gamma = 0.95``. Every knob below that has a size is given in V units, and converted with
:func:`reward_units` (``x_reward = x_V * (1 - gamma)``).

The strategies (registry names in brackets):

- count bonuses [``mbie-eb``, ``beb``]: SVR + ``beta / sqrt(n)`` (MBIE-EB, Strehl & Littman
  2008) or ``beta / (1 + n)`` (BEB, Kolter & Ng 2009), ``n = n(s, a)`` the visits of the pair;
- information gain [``isvr-ig``]: SVR + weight * the Dirichlet expected information gain of one
  more sample of the pair (it vanishes with data, unlike ISVR's entropy of the mean row, which
  tends to the outcome entropy of a random reaction and never does: the "noisy TV" trap);
- R-MAX [``rmax``] (Brafman & Tennenholtz 2002): a pair visited fewer than ``m`` times is
  *unknown* and worth the most any pair can be worth (:class:`RMaxReward`), known pairs use
  the empirical model;
- posterior sampling [``psrl``] (Strens 2000; Osband, Russo & Van Roy 2013): at each re-plan,
  draw ``T`` from the Dirichlet posterior and plan SVR on the sample;
- epsilon-greedy [``egreedy``]: SVR, and with probability ``epsilon`` a uniformly random action;
- the oracle [``oracle``]: SVR (equivalently reward ``V(s')``) on the simulated user's *true*
  dynamics, re-planned only when they or ``V`` change — the yardstick for regret.

Hooks used by :class:`~apomdp.agent.agent.AlphaPOMDPAgent`: a reward scheme that also
implements :class:`ModelShaping` plans on a model of its own (R-MAX's optimistic model, a
posterior sample, the truth) instead of the learned counts; an :class:`ActionRule` may
override the policy's action. Randomness comes from :class:`BatchRandom`, one generator per
user of a batch, so a user's draws never depend on its batch mates.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.core.learning import TransitionCounts
from apomdp.core.rewards import (
    CountBonus,
    FixedReward,
    InformationGainBonus,
    RewardScheme,
    ShapedReward,
    StateValueReward,
)
from apomdp.core.transitions import TransitionOperator
from apomdp.errors import ValidationError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def reward_units(v_units: float, discount: float) -> float:
    """A bonus in V units as an SVR reward: ``v_units * (1 - discount)``."""
    return float(v_units) * (1.0 - float(discount))


def v_units(reward: float, discount: float) -> float:
    """An SVR reward as V units: ``reward / (1 - discount)``."""
    return float(reward) / (1.0 - float(discount))


# ----------------------------------------------------------------- randomness
class BatchRandom:
    """Per-user random streams for a batch: user ``b`` draws only from ``generators[b]``.

    Uniforms are drawn in blocks per user and handed out in order, so user ``b`` sees the same
    sequence whatever the batch size (every user of a batch consumes the same number).

    Parameters
    ----------
    generators
        One :class:`numpy.random.Generator` per user (one for a single user).
    block
        Uniforms drawn per user at a time.
    """

    def __init__(self, generators: Sequence[np.random.Generator], block: int = 256) -> None:
        if len(generators) < 1:
            raise ValidationError("rng", "needs at least one generator")
        self.generators = list(generators)
        self._block = int(block)
        self._buf = np.zeros((len(self.generators), 0))
        self._pos = 0

    @property
    def size(self) -> int:
        """Number of users."""
        return len(self.generators)

    def uniforms(self, k: int) -> FloatArray:
        """The next ``k`` uniforms in ``[0, 1)`` of every user, shape ``(B, k)``."""
        if self._pos + k > self._buf.shape[1]:
            rest = self._buf[:, self._pos :]
            n = max(self._block, k)
            fresh = np.stack([g.random(n) for g in self.generators])
            self._buf = np.concatenate((rest, fresh), axis=1)
            self._pos = 0
        out = self._buf[:, self._pos : self._pos + k]
        self._pos += k
        return np.asarray(out, dtype=np.float64)


# ---------------------------------------------------------------- acting rule
@runtime_checkable
class ActionRule(Protocol):
    """Overrides the policy's (greedy) action, e.g. to explore at random."""

    def choose(self, greedy: IntArray, n_actions: int, rng: BatchRandom) -> IntArray:
        """The actions to take, given the greedy ones (shape ``batch``)."""
        ...


@dataclass(frozen=True)
class EpsilonGreedy:
    """With probability ``epsilon`` a uniformly random action, otherwise the greedy one.

    Every user draws exactly two uniforms per action (whether it explores or not).
    """

    epsilon: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.epsilon) and 0.0 <= self.epsilon <= 1.0):
            raise ValidationError("epsilon", f"must be in [0, 1], got {self.epsilon!r}")

    def choose(self, greedy: IntArray, n_actions: int, rng: BatchRandom) -> IntArray:
        """Mix the greedy actions with uniform random ones."""
        g = np.asarray(greedy, dtype=np.int64)
        u = rng.uniforms(2)
        if g.ndim == 0:
            u = u[0]
            explore, pick = bool(u[0] < self.epsilon), int(u[1] * n_actions)
            return np.asarray(min(pick, n_actions - 1) if explore else int(g), dtype=np.int64)
        if u.shape[0] != g.shape[0]:
            raise ValidationError("rng", f"has {u.shape[0]} streams for {g.shape[0]} users")
        random_action = np.minimum((u[:, 1] * n_actions).astype(np.int64), n_actions - 1)
        return np.asarray(np.where(u[:, 0] < self.epsilon, random_action, g), dtype=np.int64)


# ------------------------------------------------------------- model shaping
@runtime_checkable
class ModelShaping(Protocol):
    """A reward scheme that plans on a model of its own instead of the learned counts.

    Attributes
    ----------
    stochastic
        True if :meth:`planning_model` draws at random (then it is called only at re-plans).
    cold_start
        True if plans must start from scratch (then a plan is a function of the model and
        the rewards only, and the agent skips re-plans when neither changed).
    """

    @property
    def stochastic(self) -> bool:
        """Whether the planning model is random."""
        ...

    @property
    def cold_start(self) -> bool:
        """Whether plans start from scratch."""
        ...

    def planning_model(
        self, learned: TransitionOperator, discount: float, rng: BatchRandom | None
    ) -> TransitionOperator:
        """The model to plan (and compute rewards) on, from the learned one."""
        ...


class OptimisticModel:
    """R-MAX's planning model: known pairs use the empirical model, unknown pairs end.

    An unknown pair leads to an absorbing state of value 0; its whole optimistic value is in
    its reward (:class:`RMaxReward`), so its row is all zeros (sub-stochastic). Known rows of
    flat counts are the maximum-likelihood estimate ``N[a, s, s'] / n(s, a)`` (the prior is
    ignored); for other learners they are the learner's own rows.

    Parameters
    ----------
    learned
        The learned model (a snapshot is taken).
    known
        ``batch + (S, A)`` mask of known pairs.
    """

    def __init__(self, learned: TransitionOperator, known: NDArray[np.bool_]) -> None:
        self._known = np.asarray(known, dtype=bool)
        self._S = learned.n_states
        self._A = learned.n_actions
        self._batch = learned.batch_shape
        if isinstance(learned, TransitionCounts):
            b, a, s, s2, n = learned.cells()
            visits = learned.visits().reshape(-1, self._S, self._A)
            keep = self._known.reshape(-1, self._S, self._A)[b, s, a]
            self._cells: tuple[IntArray, ...] | None = (b[keep], a[keep], s[keep], s2[keep])
            self._weights = n[keep] / visits[b[keep], s[keep], a[keep]]
            self._learned: TransitionOperator | None = None
        else:
            self._cells = None
            self._weights = np.zeros(0)
            copy = getattr(learned, "copy", None)
            self._learned = copy() if callable(copy) else learned

    @property
    def n_states(self) -> int:
        """Number of states."""
        return self._S

    @property
    def n_actions(self) -> int:
        """Number of actions."""
        return self._A

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Batch shape of the learned model."""
        return self._batch

    @property
    def known(self) -> NDArray[np.bool_]:
        """The known pairs, ``batch + (S, A)``."""
        return self._known.copy()

    def _n_models(self) -> int:
        return int(np.prod(self._batch)) if self._batch else 1

    def _dense_rows(self) -> FloatArray:
        """``(B, S, A, S)`` rows (zero for unknown pairs)."""
        nb = self._n_models()
        if self._cells is not None:
            out = np.zeros((nb, self._S, self._A, self._S))
            b, a, s, s2 = self._cells
            np.add.at(out, (b, s, a, s2), self._weights)
            return out
        assert self._learned is not None
        t = self._learned.dense().reshape(nb, self._A, self._S, self._S)
        rows = np.swapaxes(t, 1, 2) * self._known.reshape(nb, self._S, self._A)[..., None]
        return np.asarray(rows, dtype=np.float64)

    def expectation(self, values: FloatArray) -> FloatArray:
        """``E[X(s') | s, a]`` on known rows, 0 on unknown ones, ``batch + (S, A)``."""
        nb = self._n_models()
        x = np.asarray(values, dtype=np.float64).reshape(nb, self._S)
        if self._cells is not None:
            b, a, s, s2 = self._cells
            ev = np.asarray(
                np.bincount(
                    (b * self._S + s) * self._A + a,
                    weights=self._weights * x[b, s2],
                    minlength=nb * self._S * self._A,
                ),
                dtype=np.float64,
            ).reshape(nb, self._S, self._A)
        else:
            assert self._learned is not None
            ev = self._learned.expectation(x.reshape(*self._batch, self._S)).reshape(
                nb, self._S, self._A
            )
            ev = np.where(self._known.reshape(nb, self._S, self._A), ev, 0.0)
        return np.asarray(ev.reshape(*self._batch, self._S, self._A), dtype=np.float64)

    def entropy(self) -> FloatArray:
        """Entropy in bits of the known rows (0 for unknown rows)."""
        rows = self._dense_rows()
        with np.errstate(divide="ignore", invalid="ignore"):
            terms = np.where(rows > 0, rows * np.log2(np.where(rows > 0, rows, 1.0)), 0.0)
        return np.asarray(-terms.sum(axis=-1).reshape(*self._batch, self._S, self._A))

    def policy_matrix(self, policy: IntArray) -> FloatArray:
        """Rows selected by a deterministic policy (zero rows where the pair is unknown)."""
        nb = self._n_models()
        pi = np.asarray(policy, dtype=np.int64).reshape(nb, self._S)
        rows = self._dense_rows()
        out = np.take_along_axis(rows, pi[:, :, None, None], axis=2)[:, :, 0, :]
        return np.asarray(out.reshape(*self._batch, self._S, self._S), dtype=np.float64)

    def predict(self, belief: FloatArray, action: IntArray) -> FloatArray:
        """``sum_s b(s) P(s' | s, a)`` (sub-stochastic where unknown pairs are likely)."""
        nb = self._n_models()
        bel = np.asarray(belief, dtype=np.float64).reshape(nb, self._S)
        act = np.asarray(action, dtype=np.int64).reshape(nb)
        rows = self.policy_matrix(np.broadcast_to(act[:, None], (nb, self._S))).reshape(
            nb, self._S, self._S
        )
        return np.asarray(((bel[:, :, None] * rows).sum(axis=1)).reshape(*self._batch, self._S))

    def dense(self) -> FloatArray:
        """``T[..., a, s, s']`` with zero rows for unknown pairs."""
        t = np.swapaxes(self._dense_rows(), 1, 2)
        return np.ascontiguousarray(t.reshape(*self._batch, self._A, self._S, self._S))

    def subset(self, trials: IntArray) -> OptimisticModel:
        """The models ``trials`` of a batch."""
        idx = np.asarray(trials, dtype=np.int64).reshape(-1)
        new = OptimisticModel.__new__(OptimisticModel)
        new._S, new._A = self._S, self._A
        new._batch = (int(idx.size),)
        new._known = self._known.reshape(-1, self._S, self._A)[idx]
        if self._cells is not None:
            b, a, s, s2 = self._cells
            pos = np.full(self._n_models(), -1, dtype=np.int64)
            pos[idx] = np.arange(idx.size)
            sel = np.flatnonzero(pos[b] >= 0)
            order = np.argsort(pos[b[sel]], kind="stable")
            sel = sel[order]
            new._cells = (pos[b[sel]], a[sel], s[sel], s2[sel])
            new._weights = self._weights[sel]
            new._learned = None
        else:
            assert self._learned is not None
            new._cells = None
            new._weights = np.zeros(0)
            new._learned = self._learned.subset(idx)
        return new


@dataclass(frozen=True, eq=False)
class RMaxReward:
    """R-MAX (Brafman & Tennenholtz 2002) on a base reward (SVR or a known ``R(s, a)``).

    A pair with fewer than ``m`` visits is unknown: it gets the most any pair can be worth —
    for SVR ``Q = V_max - V(s)`` (reach the best state and stay), for a known reward
    ``R_max / (1 - gamma)`` — and ends there (:class:`OptimisticModel`); known pairs get the
    base reward on the empirical model.

    Parameters
    ----------
    base
        :class:`~apomdp.core.rewards.StateValueReward` (no information term) or
        :class:`~apomdp.core.rewards.FixedReward`.
    known_after
        ``m``: visits after which a pair is known (``>= 1``).
    discount
        ``gamma`` of the plans (to value the unknown pairs).
    """

    base: StateValueReward | FixedReward
    known_after: float
    discount: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.known_after) and self.known_after >= 1):
            raise ValidationError("m", f"must be >= 1, got {self.known_after!r}")
        if not 0.0 <= self.discount < 1.0:
            raise ValidationError("discount", f"must be in [0, 1), got {self.discount}")

    stochastic = False
    cold_start = False

    def planning_model(
        self, learned: TransitionOperator, discount: float, rng: BatchRandom | None
    ) -> OptimisticModel:
        """The optimistic model for the current visits."""
        visits = getattr(learned, "visits", None)
        if visits is None:
            raise ValidationError("reward", "rmax needs a learned model (counts)")
        return OptimisticModel(learned, np.asarray(visits()) >= self.known_after)

    def matrix(self, transitions: TransitionOperator) -> FloatArray:
        """Base reward on known pairs, the optimistic value on unknown ones."""
        r_opt, cont = self.base.optimistic(transitions.n_actions, self.discount)
        q_opt = r_opt + self.discount * np.asarray(cont)[..., None, None]
        if isinstance(transitions, OptimisticModel):
            r = self.base.matrix(transitions)
            known = transitions.known
        else:  # a plain learned model: classify it first
            model = self.planning_model(transitions, self.discount, None)
            r = self.base.matrix(model)
            known = model.known
        want = (*transitions.batch_shape, transitions.n_states, transitions.n_actions)
        q_opt = np.broadcast_to(q_opt, want)
        return np.asarray(np.where(known, r, q_opt), dtype=np.float64)


@dataclass(frozen=True, eq=False)
class PosteriorSamplingReward:
    """PSRL: plan the base reward on a model drawn from the posterior at every re-plan.

    Each row ``(s, a)`` is drawn from ``Dir(pseudo_count + N[a, s, .])`` (flat counts) or each
    factor row likewise (factored learners), user ``b`` from its own stream.

    Parameters
    ----------
    base
        SVR or a known reward.
    pseudo_count
        Prior pseudo-count per cell of the sampling posterior (``> 0``).
    """

    base: RewardScheme
    pseudo_count: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.pseudo_count) and self.pseudo_count > 0):
            raise ValidationError("pseudo_count", f"must be > 0, got {self.pseudo_count!r}")

    stochastic = True
    cold_start = False

    def planning_model(
        self, learned: TransitionOperator, discount: float, rng: BatchRandom | None
    ) -> TransitionOperator:
        """A posterior sample of the learned model."""
        if rng is None:
            raise ValidationError("rng", "psrl needs random generators (one per user)")
        sample = getattr(learned, "posterior_sample", None)
        if sample is None:
            raise ValidationError("reward", "psrl needs a learned model (counts)")
        model: TransitionOperator = sample(self.pseudo_count, rng.generators)
        return model

    def matrix(self, transitions: TransitionOperator) -> FloatArray:
        """The base reward on the given (sampled) model."""
        return self.base.matrix(transitions)


@dataclass(frozen=True, eq=False)
class TrueModelReward:
    """The oracle: the base reward planned on the simulated user's true dynamics.

    Parameters
    ----------
    base
        SVR (equivalent to the reward ``V(s')``) or a known reward.
    truth
        Returns the current true model of the batch; it must return the *same* object while
        the dynamics are unchanged (re-plans are skipped then). Bound by the simulation.
    """

    base: RewardScheme
    truth: Callable[[], TransitionOperator] | None = None

    stochastic = False
    cold_start = True

    def with_truth(self, truth: Callable[[], TransitionOperator]) -> TrueModelReward:
        """The same scheme bound to a source of true models."""
        return replace(self, truth=truth)

    def planning_model(
        self, learned: TransitionOperator, discount: float, rng: BatchRandom | None
    ) -> TransitionOperator:
        """The true model."""
        if self.truth is None:
            raise ValidationError("reward", "the oracle needs the simulated user's dynamics")
        model = self.truth()
        if model.n_states != learned.n_states or model.batch_shape != learned.batch_shape:
            raise ValidationError("truth", "the true model does not match the agent's shape")
        return model

    def matrix(self, transitions: TransitionOperator) -> FloatArray:
        """The base reward on the given model."""
        return self.base.matrix(transitions)


# ------------------------------------------------------------------ families
def _values_base(values: ArrayLike, weights: ArrayLike) -> StateValueReward:
    return StateValueReward(
        np.asarray(values, dtype=np.float64), np.asarray(weights, dtype=np.float64), 0.0
    )


@dataclass(frozen=True)
class ExplorationFamily:
    """Common part of the strategy families (see :class:`~apomdp.core.rewards.RewardFamily`).

    Subclasses wrap a base reward (SVR on the trial's value functions, or a known ``R``) in
    :meth:`wrap`; knobs are recorded by :meth:`params`.
    """

    name: str = field(default="", init=False)

    @property
    def n_functions(self) -> int:
        """One random value function per trial."""
        return 1

    @property
    def info_weight(self) -> float:
        """No entropy term."""
        return 0.0

    def wrap(self, base: StateValueReward | FixedReward) -> RewardScheme:
        """The strategy's scheme on a base reward."""
        raise NotImplementedError

    def build(self, values: ArrayLike, weights: ArrayLike) -> RewardScheme:
        """The scheme for value functions ``batch + (K, S)`` and weights ``batch + (K,)``."""
        return self.wrap(_values_base(values, weights))

    def build_fixed(self, rewards: ArrayLike) -> RewardScheme:
        """The scheme for a known reward ``R[..., s, a]``."""
        return self.wrap(FixedReward(np.asarray(rewards, dtype=np.float64)))

    def params(self) -> dict[str, Any]:
        """Knob values (plain data)."""
        return {}

    def action_rule(self) -> ActionRule | None:
        """Greedy acting."""
        return None

    @property
    def needs_true_model(self) -> bool:
        """Only the oracle does."""
        return False


def _positive(value: float, name: str, allow_zero: bool = True) -> float:
    v = float(value)
    ok = np.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        raise ValidationError(name, f"must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return v


@dataclass(frozen=True)
class CountBonusFamily(ExplorationFamily):
    """SVR + ``beta * f(n(s, a))``: MBIE-EB (``f = 1/sqrt(n)``) or BEB (``f = 1/(1+n)``).

    Parameters
    ----------
    kind
        ``"mbie-eb"`` or ``"beb"``.
    beta_v
        Bonus weight in V units (points of ``V`` per bonus unit).
    discount
        ``gamma``, to convert ``beta_v`` into reward units.
    """

    kind: str = "mbie-eb"
    beta_v: float = 0.0
    discount: float = 0.95

    def __post_init__(self) -> None:
        CountBonus(self.kind)  # validates the kind
        _positive(self.beta_v, "beta_v")
        object.__setattr__(self, "name", self.kind)

    @property
    def beta(self) -> float:
        """The weight in reward units, ``beta_v * (1 - gamma)``."""
        return reward_units(self.beta_v, self.discount)

    def wrap(self, base: StateValueReward | FixedReward) -> RewardScheme:
        """``ShapedReward(base, CountBonus(kind), beta)``."""
        return ShapedReward(base, CountBonus(self.kind), self.beta)

    def params(self) -> dict[str, Any]:
        """``beta_v`` and the derived ``beta``."""
        return {"beta_v": self.beta_v, "beta": self.beta}


@dataclass(frozen=True)
class InformationGainFamily(ExplorationFamily):
    """ISVR with the Dirichlet expected information gain instead of the entropy (``isvr-ig``).

    Parameters
    ----------
    info_weight_v
        Weight in V units per bit of expected information gain.
    discount
        ``gamma`` (``weight_per_bit = info_weight_v * (1 - gamma)``).
    """

    info_weight_v: float = 20.0
    discount: float = 0.95

    def __post_init__(self) -> None:
        _positive(self.info_weight_v, "info_weight_v")
        object.__setattr__(self, "name", "isvr-ig")

    @property
    def weight_per_bit(self) -> float:
        """Reward units per bit."""
        return reward_units(self.info_weight_v, self.discount)

    def wrap(self, base: StateValueReward | FixedReward) -> RewardScheme:
        """``ShapedReward(base, InformationGainBonus(), weight_per_bit)``."""
        return ShapedReward(base, InformationGainBonus(), self.weight_per_bit)

    def params(self) -> dict[str, Any]:
        """``info_weight_v`` and the derived weight per bit."""
        return {"info_weight_v": self.info_weight_v, "weight_per_bit": self.weight_per_bit}


@dataclass(frozen=True)
class RMaxFamily(ExplorationFamily):
    """R-MAX: pairs visited fewer than ``m`` times are optimistic (see :class:`RMaxReward`)."""

    m: float = 1.0
    discount: float = 0.95

    def __post_init__(self) -> None:
        if not (np.isfinite(self.m) and self.m >= 1):
            raise ValidationError("m", f"must be >= 1, got {self.m!r}")
        object.__setattr__(self, "name", "rmax")

    def wrap(self, base: StateValueReward | FixedReward) -> RewardScheme:
        """``RMaxReward(base, m, gamma)``."""
        return RMaxReward(base, self.m, self.discount)

    def params(self) -> dict[str, Any]:
        """``m``."""
        return {"m": self.m}


@dataclass(frozen=True)
class PosteriorSamplingFamily(ExplorationFamily):
    """PSRL with a Dirichlet prior of ``pseudo_count`` per cell (see
    :class:`PosteriorSamplingReward`)."""

    pseudo_count: float = 1e-3

    def __post_init__(self) -> None:
        _positive(self.pseudo_count, "pseudo_count", allow_zero=False)
        object.__setattr__(self, "name", "psrl")

    def wrap(self, base: StateValueReward | FixedReward) -> RewardScheme:
        """``PosteriorSamplingReward(base, pseudo_count)``."""
        return PosteriorSamplingReward(base, self.pseudo_count)

    def params(self) -> dict[str, Any]:
        """``pseudo_count``."""
        return {"pseudo_count": self.pseudo_count}


@dataclass(frozen=True)
class EpsilonGreedyFamily(ExplorationFamily):
    """SVR acted epsilon-greedily (see :class:`EpsilonGreedy`)."""

    epsilon: float = 0.1

    def __post_init__(self) -> None:
        EpsilonGreedy(self.epsilon)
        object.__setattr__(self, "name", "egreedy")

    def wrap(self, base: StateValueReward | FixedReward) -> RewardScheme:
        """The base reward itself."""
        return base

    def params(self) -> dict[str, Any]:
        """``epsilon``."""
        return {"epsilon": self.epsilon}

    def action_rule(self) -> ActionRule:
        """:class:`EpsilonGreedy`."""
        return EpsilonGreedy(self.epsilon)


@dataclass(frozen=True)
class OracleFamily(ExplorationFamily):
    """The oracle (see :class:`TrueModelReward`); the simulation binds the true dynamics.

    Parameters
    ----------
    functions
        ``K`` random value functions per trial, combined with their weights: the ``K`` of the
        strategy the oracle is the yardstick of (MSVR's 3), so that both meet the same
        ``V_w(s)`` on the same seeds.
    """

    functions: int = 1

    def __post_init__(self) -> None:
        k = self.functions
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
            raise ValidationError("n_functions", f"must be an integer >= 1, got {k!r}")
        object.__setattr__(self, "name", "oracle")

    @property
    def n_functions(self) -> int:
        """``K`` (see ``functions``)."""
        return int(self.functions)

    def wrap(self, base: StateValueReward | FixedReward) -> RewardScheme:
        """``TrueModelReward(base)`` (unbound)."""
        return TrueModelReward(base)

    @property
    def needs_true_model(self) -> bool:
        """True."""
        return True
