"""One simulated trial of an experiment run as a recording (:mod:`apomdp.recordings.mcap`).

The source is the trial's rows of ``data/steps/<condition id>.parquet`` (see
:mod:`apomdp.experiments.results`): per iteration the state's levels, the action, the model reward
and the mean entropy at acting time. Iteration ``i`` (0-based) becomes the decision of step
``i + 1`` (the session convention: the step counts the observations accepted, so step ``k``
acts after ``k - 1`` learned transitions), logged at ``i`` seconds of a synthetic clock that
starts at 0. The session id written is ``"<condition id>/<trial>"``; trials are numbered from
0, as in the Parquet ``trial`` column.

What is not stored, and how it is recovered (or not):

- **Policy versions.** The simulator re-plans after sample ``k`` when the schedule says so
  (:meth:`ReplanSchedule.due`), and every re-plan installs a new policy, except for a strategy
  that plans from scratch on a model of its own (``cold_start``: the oracle), which skips a
  re-plan while its true model and rewards are unchanged — that depends on the simulated
  users' dynamics, not on the condition alone. So the version acting at iteration ``i`` is
  ``1 + #{k in 1..i : due(k)}`` for every strategy but those; for them (and for a schedule
  this version cannot read back from the parameters) 0 is written, meaning "not recorded".
- **Model summaries.** With exact observation the learner integrates exactly the stored
  transitions ``(state, action, next_state)``, so a fresh learner of the condition's kind (the
  prior, forgetting or a window) fed those transitions is the trial's learner; the rebuilt mean
  entropy is checked against the stored one at every iteration. With a noisy sensor
  (``observation_accuracy < 1``) the agent learned expected counts from observations that are
  not stored, and a factored learner's summary has no flat cells (and its parents come from the
  scenario): no model summaries are written then, and the recording's note says why.
  Summaries are written at step 1, at every step acting with a new policy version (only when
  the versions are known) and for the final model after the trial's last transition (step
  ``n + 1``, ``n`` samples, at ``n`` seconds).

Needs ``apomdp[report]`` (pyarrow) to read the Parquet file.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apomdp.agent.schedule import Growing, ReplanSchedule, from_period
from apomdp.config import registry
from apomdp.errors import ValidationError
from apomdp.experiments.stored import StoredCondition, StoredRun, load_run, read_table
from apomdp.learning.counts import TransitionCounts
from apomdp.learning.forgetting import ForgettingMode
from apomdp.learning.learners import Learning
from apomdp.recordings.mcap import Decision, ModelSummary, Recording
from apomdp.rewards.schemes import ModelShaping

IntArray = NDArray[np.int64]

#: Seconds of the synthetic clock per iteration.
SECONDS_PER_ITERATION = 1
_NS = 1_000_000_000
#: Relative tolerance of the check of the rebuilt entropy against the stored one.
ENTROPY_TOLERANCE = 1e-9

_GROWING = re.compile(r"growing ceil\(i/(\d+)\)")


def select_condition(run: StoredRun, condition: str | None) -> StoredCondition:
    """The condition ``condition`` (an id) of a run; ``None`` if the run has only one.

    Raises
    ------
    ValidationError
        Naming ``condition`` if it is unknown (listing the ids), omitted while there are
        several, or has no stored results.
    """
    ids = [c.id for c in run.conditions]
    if not ids:
        raise ValidationError("results", f"{run.root} has no conditions")
    if condition is None:
        if len(ids) > 1:
            raise ValidationError(
                "condition",
                f"required: {run.root} has {len(ids)} conditions ({', '.join(ids)})",
            )
        chosen = run.conditions[0]
    else:
        found = [c for c in run.conditions if c.id == condition]
        if not found:
            raise ValidationError(
                "condition",
                f"unknown condition {condition!r} in {run.root} (choose from {', '.join(ids)})",
            )
        chosen = found[0]
    if not chosen.complete:
        raise ValidationError(
            "condition", f"{chosen.id} has no stored results (status: {chosen.status})"
        )
    return chosen


def schedule_of(params: Mapping[str, Any]) -> ReplanSchedule | None:
    """The re-plan schedule recorded in a condition's parameters, or ``None`` if unreadable."""
    t_c = params.get("replan_every")
    schedule: ReplanSchedule | None = None
    if isinstance(t_c, int) and not isinstance(t_c, bool) and t_c >= 0:
        schedule = from_period(t_c)
    else:
        m = _GROWING.fullmatch(str(params.get("schedule", "")))
        if m is not None and int(m.group(1)) >= 1:
            schedule = Growing(int(m.group(1)))
    if schedule is None or schedule.describe() != params.get("schedule"):
        return None
    return schedule


def _skips_replans(params: Mapping[str, Any]) -> bool | None:
    """Whether the strategy may skip a due re-plan (``None``: unknown strategy)."""
    try:
        family = registry.reward_family(str(params.get("reward")))
    except ValidationError:
        return None
    n_states = int(params.get("n_states", 1))
    scheme = family.build(np.zeros((1, n_states)), np.ones(1))
    return isinstance(scheme, ModelShaping) and bool(scheme.cold_start)


def policy_versions(params: Mapping[str, Any]) -> tuple[IntArray | None, str | None]:
    """The policy version acting at each iteration of any trial of a condition.

    Returns
    -------
    versions, reason
        ``versions[i]`` for ``i`` in ``0..iterations-1``, or ``None`` with the reason why they
        are not derivable from the parameters (see the module docstring).
    """
    n = int(params["iterations"])
    schedule = schedule_of(params)
    if schedule is None:
        return None, f"the schedule {params.get('schedule')!r} is not known to this version"
    skips = _skips_replans(params)
    if skips is None:
        return None, f"the strategy {params.get('reward')!r} is not known to this version"
    if skips:
        return None, (
            f"{params.get('reward')} skips re-plans while its planning model is unchanged, "
            "which the results do not record"
        )
    due = np.array([schedule.due(k) for k in range(1, n)], dtype=np.int64)
    return np.concatenate(([1], 1 + np.cumsum(due))).astype(np.int64), None


def learner_of(params: Mapping[str, Any]) -> tuple[TransitionCounts | None, str | None]:
    """A fresh flat learner equal to a trial's, or ``None`` with the reason it cannot be."""
    if float(params.get("observation_accuracy", 1.0)) != 1.0:
        return None, "the agent learned from noisy observations, which the results do not store"
    options = dict(params.get("learning") or {})
    if options.get("factored"):
        return None, "a factored model has no flat cells to summarise"
    unknown = set(options) - {"forgetting", "forgetting_mode", "window"}
    if unknown:
        return None, f"learner options {sorted(unknown)} are not known to this version"
    learning = Learning(
        prior=float(params["prior"]),
        forgetting=float(options.get("forgetting", 1.0)),
        forgetting_mode=ForgettingMode.parse(str(options.get("forgetting_mode", "pair"))),
        window=None if options.get("window") is None else int(options["window"]),
    )
    learner = learning.build(int(params["n_states"]), int(params["n_actions"]))
    assert isinstance(learner, TransitionCounts)
    return learner, None


def _summary(
    learner: TransitionCounts, samples: int, step: int, version: int, time_ns: int
) -> ModelSummary:
    _, a, s, s2, n = learner.cells()
    return ModelSummary(
        step=step,
        samples=samples,
        effective_samples=float(learner.n_samples),
        mean_entropy=float(learner.mean_entropy()),
        policy_version=version,
        n_states=learner.n_states,
        n_actions=learner.n_actions,
        prior=learner.prior,
        cells=tuple(
            (int(x), int(y), int(z), float(m)) for x, y, z, m in zip(a, s, s2, n, strict=True)
        ),
        time_ns=time_ns,
    )


def _trial_rows(cond: StoredCondition, trial: int, variables: list[str]) -> dict[str, Any]:
    """The trial's columns as arrays, in iteration order (checked complete)."""
    names = ["trial", "iteration", "state", *(f"state_{v}" for v in variables)]
    names += ["action", "next_state", "reward", "entropy"]
    table = read_table(cond.steps_path(), names)
    mask = table.column("trial").to_numpy() == trial
    it = table.column("iteration").to_numpy()[mask]
    order = np.argsort(it, kind="stable")
    n = int(cond.params["iterations"])
    if not np.array_equal(it[order], np.arange(n)):
        raise ValidationError(
            "results",
            f"{cond.steps_path()} has {int(mask.sum())} rows for trial {trial}, expected "
            f"iterations 0..{n - 1}",
        )
    return {k: table.column(k).to_numpy()[mask][order] for k in names[2:]}


def trial_recording(
    root: str | os.PathLike[str], condition: str | None = None, trial: int | None = None
) -> Recording:
    """The recording of one trial of a results directory.

    Parameters
    ----------
    root
        The results directory (``apomdp run --out``).
    condition
        The condition id (``None``: the run's only condition).
    trial
        The trial, 0-based as in the Parquet ``trial`` column (``None``: the only trial).

    Raises
    ------
    ValidationError
        Naming ``condition`` or ``trial`` for a bad choice (unknown ids listed, the trial's
        range given), or ``results`` for an unreadable directory.
    """
    run = load_run(root)
    cond = select_condition(run, condition)
    params = cond.params
    n_trials = int(params["trials"])
    if trial is None:
        if n_trials != 1:
            raise ValidationError(
                "trial", f"required: condition {cond.id} has {n_trials} trials (0..{n_trials - 1})"
            )
        trial = 0
    if isinstance(trial, bool) or not 0 <= trial < n_trials:
        raise ValidationError(
            "trial",
            f"must be in 0..{n_trials - 1} (condition {cond.id} has {n_trials} trials), "
            f"got {trial}",
        )
    variables = [str(v) for v in cond.scenario["variables"]]
    actions = [str(a) for a in cond.scenario["actions"]]
    cols = _trial_rows(cond, trial, variables)
    n = int(params["iterations"])
    versions, why_versions = policy_versions(params)
    learner, why_model = learner_of(params)
    levels = np.stack([cols[f"state_{v}"] for v in variables], axis=1).astype(np.int64)
    state = cols["state"].astype(np.int64)
    action = cols["action"].astype(np.int64)
    nxt = cols["next_state"].astype(np.int64)
    entropy = cols["entropy"].astype(np.float64)
    messages: list[Decision | ModelSummary] = []
    shown = 0  # the version of the last model summary
    for i in range(n):
        version = 0 if versions is None else int(versions[i])
        t = i * SECONDS_PER_ITERATION * _NS
        if learner is not None:
            h = float(learner.mean_entropy())
            if abs(h - entropy[i]) > ENTROPY_TOLERANCE * max(1.0, abs(entropy[i])):
                learner, why_model = (
                    None,
                    (f"the rebuilt model does not reproduce the stored entropy at iteration {i}"),
                )
                messages = [m for m in messages if isinstance(m, Decision)]
            elif i == 0 or (versions is not None and version != shown):
                messages.append(_summary(learner, i, i + 1, version, t))
                shown = version
        messages.append(
            Decision(
                step=i + 1,
                observation=tuple(int(x) for x in levels[i]),
                action=int(action[i]),
                action_name=actions[int(action[i])],
                reward=float(cols["reward"][i]),
                mean_entropy=float(entropy[i]),
                policy_version=version,
                time_ns=t,
            )
        )
        if learner is not None:
            learner.record(state[i], action[i], nxt[i])
    if learner is not None:
        final = 0 if versions is None else int(versions[-1])
        messages.append(_summary(learner, n, n + 1, final, n * SECONDS_PER_ITERATION * _NS))
    notes = [f"policy versions: 0 (not recorded): {why_versions}"] if why_versions else []
    if why_model:
        notes.append(f"no model summaries: {why_model}")
    metadata = {
        "source": "run",
        "results": str(run.root),
        "condition_id": cond.id,
        "label": cond.label,
        "trial": str(trial),
        "scenario": str(cond.scenario.get("name", "")),
        "actions": json.dumps(actions),
        "clock": f"synthetic: iteration i at i * {SECONDS_PER_ITERATION} s",
    }
    return Recording(
        f"{cond.id}/{trial}",
        tuple(variables),
        tuple(messages),
        metadata,
        "; ".join(notes) or None,
    )
