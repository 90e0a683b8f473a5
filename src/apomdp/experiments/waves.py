"""Users in waves: before each wave, the new users' prior is fit from the finished users.

With a population prior (``Condition.population_prior`` ``pooled`` or ``mixture``) a
condition's trials are users arriving in order. They are cut into waves of ``wave`` users;
wave ``w`` holds trials ``w * wave .. (w + 1) * wave - 1`` and runs in parallel like any
batch of trials. Before it starts, the prior is fit from the transition counts of every user
of the earlier waves (:func:`~apomdp.priors.population.fit_population_prior`, on flat
counts, or on factor counts for a factored learner; the mixture's EM draws from
:func:`prior_generator`). The first wave has no earlier users and learns from the
flat prior, as the paper's users do.

Each trial still draws its user, values and streams from ``SeedSequence(seed,
spawn_key=(i,))``, and a wave's prior depends only on the earlier waves' trials, so the
results are identical for any number of workers and any chunking within a wave (the waves fix
the order).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np

from apomdp.errors import ValidationError
from apomdp.experiments.condition import Condition
from apomdp.experiments.oracle import regret_curves
from apomdp.priors.factored import FactorLayout
from apomdp.priors.population import (
    PRIOR_SPAWN_KEY,
    PopulationPrior,
    fit_population_prior,
    user_counts,
)
from apomdp.simulation.episode import EpisodeBatch


@dataclass(frozen=True, eq=False)
class Wave:
    """One wave: its index, its first trial, and the prior its users start from.

    Attributes
    ----------
    index
        Wave number ``w`` (0 first).
    first_trial
        The condition's trial index of the wave's first user.
    prior
        The fitted population prior (``None``: the flat prior, the first wave).
    """

    index: int
    first_trial: int
    prior: PopulationPrior | None

    def describe(self) -> dict[str, Any]:
        """Plain data: the wave, its first trial, and its prior's description."""
        return {
            "wave": self.index,
            "first_trial": self.first_trial,
            "prior": None if self.prior is None else self.prior.describe(),
        }


def wave_bounds(trials: int, wave: int) -> list[tuple[int, int]]:
    """``[start, stop)`` of every wave of ``trials`` users in waves of ``wave``."""
    if wave < 1:
        raise ValidationError("wave", f"must be >= 1, got {wave}")
    return [(a, min(a + wave, trials)) for a in range(0, trials, wave)]


def prior_generator(seed: int, index: int) -> np.random.Generator:
    """The stream of wave ``index``'s prior fit: ``SeedSequence(seed, spawn_key=PRIOR_SPAWN_KEY
    + (index,))``."""
    seq = np.random.SeedSequence(seed, spawn_key=(*PRIOR_SPAWN_KEY, index))
    return np.random.Generator(np.random.PCG64(seq))


def wave_condition(condition: Condition, start: int, stop: int) -> Condition:
    """The condition holding a wave's ``stop - start`` trials (seeds offset by :class:`Wave`)."""
    return replace(condition, trials=stop - start)


RunWave = Callable[[Condition, Wave, Callable[[int, int], None] | None], Sequence[EpisodeBatch]]


def run_waves(
    condition: Condition,
    run_wave: RunWave,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[list[EpisodeBatch], list[Wave]]:
    """Run ``condition``'s users wave after wave, fitting the prior in between.

    Parameters
    ----------
    condition
        A condition with a population prior.
    run_wave
        ``run_wave(wave_condition, wave, progress)`` runs every trial of ``wave_condition``
        (trial ``j`` of it being trial ``wave.first_trial + j`` of the condition) from
        ``wave.prior``; the batches in trial order.
    progress
        Optional ``f(done_trial_steps, total_trial_steps)`` over the whole condition.

    Returns
    -------
    tuple
        The batches of every wave in trial order, and the waves.
    """
    if not condition.waves:
        raise ValidationError("population_prior", "this condition has no population prior")
    total = condition.trials * condition.iterations
    n_s, n_a = condition.scenario.n_states, condition.scenario.n_actions
    learning = condition.setup.learning
    layout = (
        FactorLayout(condition.scenario.space, n_a, learning.parents, learning.effects)
        if learning.factored
        else None
    )
    batches: list[EpisodeBatch] = []
    waves: list[Wave] = []
    finished: list[np.ndarray] = []
    for index, (start, stop) in enumerate(wave_bounds(condition.trials, condition.wave)):
        prior = None
        if finished:
            prior = fit_population_prior(
                condition.population_prior,
                np.concatenate(finished),
                prior_generator(condition.seed, index),
                prior=condition.prior,
                layout=layout,
            )
        wave = Wave(index, start, prior)
        done_before = start * condition.iterations

        def tick(done: int, _total: int, offset: int = done_before) -> None:
            if progress is not None:
                progress(offset + done, total)

        part = list(run_wave(wave_condition(condition, start, stop), wave, tick))
        batches.extend(part)
        waves.append(wave)
        finished.extend(
            user_counts(b.states, b.actions, n_s, n_a)
            if layout is None
            else layout.user_counts(b.states, b.actions)
            for b in part
        )
    if progress is not None:
        progress(total, total)
    return batches, waves


class WaveResult(Protocol):
    """What :func:`wave_metrics` reads of a run (a
    :class:`~apomdp.experiments.runner.ConditionResult`)."""

    @property
    def metrics(self) -> dict[str, np.ndarray]:
        """Per-trial metric arrays."""
        ...

    @property
    def true_values(self) -> np.ndarray:
        """True value per trial and step."""
        ...

    @property
    def waves(self) -> tuple[dict[str, Any], ...]:
        """Each wave's description."""
        ...


def wave_metrics(result: WaveResult, oracle: WaveResult | None = None) -> list[dict[str, Any]]:
    """Per wave: its users, ``t_3``, top-value share, mean true value; with the oracle's run on
    the same users, the oracle's ``t_3``, ``t_3 / t_3(oracle)`` and the mean final regret.

    Parameters
    ----------
    result
        A condition run with a population prior (its ``waves`` say where each wave starts).
    oracle
        The oracle's run of the same users (:func:`~apomdp.experiments.oracle.
        oracle_condition`), or ``None``.

    Returns
    -------
    list of dict
        One entry per wave: ``wave``, ``first_trial``, ``users``, ``top3_percent``,
        ``top_value_percent``, ``mean_value``, ``prior`` (its description, ``None`` for the
        flat first wave) and, with ``oracle``, ``oracle_top3_percent``, ``top3_ratio`` (``None``
        when the oracle's ``t_3`` is 0) and ``regret``.
    """
    if not result.waves:
        raise ValidationError("population_prior", "the result has no waves")
    t3 = result.metrics["top3_percent"]
    tv = result.metrics["top_value_percent"]
    mv = result.metrics["mean_value"]
    regret = None
    if oracle is not None:
        regret = regret_curves(result.true_values, oracle.true_values)[:, -1]
    starts = [int(w["first_trial"]) for w in result.waves] + [t3.size]
    out: list[dict[str, Any]] = []
    for w, a, b in zip(result.waves, starts[:-1], starts[1:], strict=True):
        entry: dict[str, Any] = {
            "wave": int(w["wave"]),
            "first_trial": a,
            "users": b - a,
            "top3_percent": float(t3[a:b].mean()),
            "top_value_percent": float(tv[a:b].mean()),
            "mean_value": float(mv[a:b].mean()),
            "prior": w["prior"],
        }
        if oracle is not None and regret is not None:
            o3 = float(oracle.metrics["top3_percent"][a:b].mean())
            entry["oracle_top3_percent"] = o3
            entry["top3_ratio"] = entry["top3_percent"] / o3 if o3 > 0 else None
            entry["regret"] = float(regret[a:b].mean())
        out.append(entry)
    return out
