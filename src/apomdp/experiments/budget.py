"""Memory budgets of experiment runs: refuse what cannot fit, size the batches of what can.

A condition's trials run in batches; a batch holds its agents (:func:`~apomdp.agent.memory.
agent_memory`), its simulated users and its time series, and the finished condition holds every
trial's series. :func:`trials_per_batch` checks both against the run's budget *before* anything
runs or is stored, and returns the largest batch that fits; since a trial's results never depend
on its batch, smaller batches only cost speed.
"""

from __future__ import annotations

import os

from apomdp.agent.memory import MemoryEstimate, agent_memory, human
from apomdp.errors import ValidationError
from apomdp.experiments.condition import Condition
from apomdp.priors.population import FIT_COPIES

#: Floats recorded per trial and iteration (states, actions, rewards, entropy, ranks, true
#: values, impacts) plus the stored steps table and its conversion (about 3x).
RESULT_WORDS = 24


def physical_memory() -> int | None:
    """This machine's RAM in bytes (``None`` where the OS does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):
        return None


def default_budget() -> int:
    """Half of the machine's RAM, at most 8 GiB (8 GiB when it is unknown)."""
    ram = physical_memory()
    cap = 8 << 30
    return cap if ram is None else min(cap, ram // 2)


def batch_memory(condition: Condition, batch: int) -> MemoryEstimate:
    """The estimated memory of one batch of ``batch`` trials of ``condition``."""
    sc = condition.scenario
    n = condition.iterations
    est = agent_memory(condition.setup, batch, n)
    users = condition.users.memory_bytes(batch, sc.n_states, sc.n_actions, n)
    series = batch * (8 * (n + 1) + condition.reward.n_functions * sc.n_states) * 8
    return est + MemoryEstimate({"simulated users": users, "time series": series})


def results_bytes(condition: Condition) -> int:
    """The estimated memory of the finished condition's results (all trials' series), and
    with a population prior the finished users' counts and the fits between waves."""
    return condition.trials * (condition.iterations + 1) * RESULT_WORDS * 8 + prior_fit_bytes(
        condition
    )


def prior_fit_bytes(condition: Condition) -> int:
    """The finished users' counts a population prior is fit from, with the fit's working copies:
    ``trials`` users of ``A * S**2`` cells (flat) or of the factor cells (factored); 0 without
    a population prior."""
    if not condition.waves:
        return 0
    sc = condition.scenario
    learning = condition.setup.learning
    if learning.factored:
        from apomdp.priors.factored import FactorLayout

        cells = FactorLayout(sc.space, sc.n_actions, learning.parents).n_cells
    else:
        cells = sc.n_actions * sc.n_states * sc.n_states
    return condition.trials * cells * 8 * FIT_COPIES


def trials_per_batch(
    condition: Condition, budget: int, workers: int = 1, largest: int = 500
) -> int:
    """The largest batch (at most ``largest`` trials) that fits ``budget`` with ``workers``
    batches running at once next to the condition's results.

    Raises
    ------
    ValidationError
        Naming ``trials`` when the results alone exceed the budget, or ``scenario`` when one
        trial does not fit (with the estimate and the budget).
    """
    results = results_bytes(condition)
    fits = prior_fit_bytes(condition)
    if fits and results > budget:
        raise ValidationError(
            "population_prior",
            f"{condition.trials} users' counts of {condition.scenario.n_states} states x "
            f"{condition.scenario.n_actions} actions: fitting the prior between waves needs "
            f"about {human(fits)}, over the memory budget of {human(budget)} (--max-memory); "
            "--factored learns and fits on far fewer cells",
        )
    if results > budget:
        raise ValidationError(
            "trials",
            f"{condition.trials} trials x {condition.iterations} iterations: the results need "
            f"about {human(results)}, over the memory budget of {human(budget)} "
            "(--max-memory)",
        )
    per_worker = (budget - results) // max(1, workers)
    one = batch_memory(condition, 1)
    if one.total > per_worker:
        raise ValidationError(
            "scenario",
            f"{condition.scenario.name!r} ({condition.scenario.n_states} states x "
            f"{condition.scenario.n_actions} actions): one trial needs about {one.describe()}, "
            f"over the {human(per_worker)} a worker may use of the budget of {human(budget)} "
            "(--max-memory)",
        )
    best = 1
    hi = min(largest, condition.trials)
    while best < hi:  # the estimate grows with the batch: the largest batch that fits
        mid = (best + hi + 1) // 2
        if batch_memory(condition, mid).total <= per_worker:
            best = mid
        else:
            hi = mid - 1
    return best
