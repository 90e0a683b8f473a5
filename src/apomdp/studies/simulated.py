"""A study's conditions run with simulated users, to set beside the people (``study report
--simulate N``).

Each condition becomes an experimental condition of the simulator (:mod:`apomdp.experiments`):
the same scenario, reward, solver, ``t_c``, learner and value functions, ``N`` simulated users of
the paper's kind (a new deterministic random user per trial), each as long as the study's
sessions (its ``steps``; with a time limit only, as long as the longest session run), seeded by
the study's seed. Knobs that only sessions have are set aside: ``replan`` (a simulation re-plans
in step), ``population`` (the simulator's population prior works in waves of users, not from a
service's stored sessions) — :func:`simulated_series` says which it set aside.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from apomdp.config import build
from apomdp.config.fields import Surface
from apomdp.config.options import check_options
from apomdp.config.session import SessionConfig
from apomdp.config.session_setup import resolve
from apomdp.experiments.runner import run_condition
from apomdp.problem.values import ValueFunction
from apomdp.studies.analysis import ConditionSeries, condition_values, rank_count, series_of
from apomdp.studies.export import dense_ranks
from apomdp.studies.spec import StudySpec

#: Session knobs a simulation does not have (set aside, and said so).
SESSION_ONLY = (
    "replan",
    "values",
    "population",
    "population_prior",
    "seed",
    "spawn_key",
    "scenario",
)


def simulated_series(
    spec: StudySpec, condition: str, users: int, steps: int, workers: int | None = 1
) -> tuple[ConditionSeries, list[str]]:
    """The condition run with ``users`` simulated users of ``steps`` steps each; returns its
    Fig. 8 statistics and the session knobs set aside."""
    knobs = spec.condition(condition).knobs
    config = SessionConfig.from_mapping(spec.session_config(condition, 0, 1))
    setup = resolve(config)
    scenario = setup.scenario
    if knobs.get("values") is not None:  # the condition's own V(s): the users are valued by it
        values, weights = setup.tables.arrays()
        scenario = dataclasses.replace(
            scenario,
            values=tuple(ValueFunction(v, "condition") for v in values),
            weights=tuple(float(w) for w in weights),
        )
    offline = {k: v for k, v in knobs.items() if k not in SESSION_ONLY}
    set_aside = sorted(k for k in knobs if k in ("population", "population_prior"))
    options = check_options(
        {**offline, "trials": users, "iterations": steps, "seed": spec.seed}, Surface.SPEC
    )
    result = run_condition(build.condition(options, scenario), workers=workers)
    fixed = condition_values(spec, condition)
    ranks = []
    for k in range(users):
        with np.errstate(all="ignore"):
            v = fixed if fixed is not None else result.weights[k] @ result.values[k]
        ranks.append(dense_ranks(np.asarray(v))[result.states[k, :-1]].tolist())
    series = series_of(
        condition,
        result.rewards.tolist(),
        result.entropy.tolist(),
        ranks,
        rank_count(spec, condition),
        scenario.n_states,
    )
    return series, set_aside
