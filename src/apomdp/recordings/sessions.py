"""A stored session as a recording (:mod:`apomdp.recordings.mcap`), for robot tools.

The store logs only ``(step, state, action, time)`` per step and the installed background
plans. Everything else a recording holds is recomputed by replaying that log through a fresh
session exactly as a restart does (:meth:`Session.replay`): the reward ``R(s, a)`` of the
logged action, the mean entropy ``H(T)`` and the policy version at acting time, and the learned
model. The logged action is the truth, also where a re-solve (a SARSOP ``timeout``) would now
choose another one; such differences are counted in the recording's note.

Model summaries: one at step 1 (the initial policy), one at every step acting with a new
policy version (the model at that step's acting time: in sync mode the model the new policy
was solved on; in background mode the model when the new policy first acted, which may hold a
few samples more than its snapshot), and one for the final model (what
:meth:`SessionService.model` reports; left out when it is the last one written already).
Log times are the steps' stored wall times (the final summary: the last step's, or the
session's creation time if it has no steps).

The database is only read: a missing file is refused (not created), the replay writes
nothing and starts no background re-plan.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor, Future
from pathlib import Path
from typing import Any, TypeVar

from apomdp.errors import ApomdpError
from apomdp.recordings.mcap import Decision, ModelSummary, Recording
from apomdp.service.errors import NotFound
from apomdp.service.session_replay import ReplayedStep
from apomdp.service.session_restore import restore_session
from apomdp.service.store import Store, StoredSession, StoreError
from apomdp.service.views import ModelSnapshot, StepResult

_T = TypeVar("_T")


class _NoPlans(Executor):
    """An executor that runs nothing: a replay must not re-plan (nor log the plan)."""

    def submit(self, fn: Callable[..., _T], /, *args: Any, **kwargs: Any) -> Future[_T]:
        raise RuntimeError("a recording does not re-plan")


def _ns(seconds: float) -> int:
    return max(0, round(seconds * 1_000_000_000))


def summary_of(
    model: ModelSnapshot, step: int, mean_entropy: float, version: int, time_ns: int
) -> ModelSummary:
    """A recording's model summary of a session's model snapshot."""
    return ModelSummary(
        step=step,
        samples=model.samples,
        effective_samples=model.effective_samples,
        mean_entropy=mean_entropy,
        policy_version=version,
        n_states=model.n_states,
        n_actions=model.n_actions,
        prior=model.prior,
        cells=tuple((a, s, s2, float(n)) for a, s, s2, n in model.cells),
        time_ns=time_ns,
    )


def decision_of(result: StepResult, observation: Sequence[int], time_ns: int) -> Decision:
    """A recording's decision of a step's reply and the observation it answered."""
    why = result.explanation
    return Decision(
        step=result.step,
        observation=tuple(int(v) for v in observation),
        action=result.action,
        action_name=result.action_name,
        reward=result.reward,
        mean_entropy=result.mean_entropy,
        policy_version=result.policy_version,
        time_ns=time_ns,
        override=why is not None and why.override,
        suggested_action=None if why is None else why.suggested,
        value_impact=0.0 if why is None else why.value_impact,
        info_bonus=0.0 if why is None else why.info_bonus,
        top_actions=() if why is None else tuple(why.actions[a] for a, _ in why.top),
        top_values=() if why is None else tuple(v for _, v in why.top),
        complete=result.complete,
    )


def load_stored(db: str | Path, session_id: str) -> StoredSession:
    """One session of the database at ``db``, read without creating or changing the file.

    Raises
    ------
    StoreError
        If ``db`` is missing, not a file, or not a session database.
    NotFound
        If the session is not stored there.
    """
    path = Path(db)
    store = Store.existing(path)
    try:
        stored = store.load(session_id)
    finally:
        store.close()
    if stored is None:
        raise NotFound("session", f"no session {session_id!r} in {path}")
    if not isinstance(stored.config, Mapping) or not isinstance(stored.values, Mapping):
        raise StoreError(f"db: session {session_id} has a corrupt record (not JSON objects)")
    return stored


def replay_recording(stored: StoredSession, store: Store) -> Recording:
    """The recording of a stored session, by replaying its logs.

    Parameters
    ----------
    stored
        The session as :meth:`Store.load` returned it.
    store
        Handed to the replayed session, which writes nothing to it (a closed store will do).

    Raises
    ------
    StoreError
        If the session cannot be replayed (inconsistent logs, a configuration this version
        refuses).
    """
    messages: list[Decision | ModelSummary] = []
    version = 0  # of the last model summary (versions start at 1)

    def on_step(rs: ReplayedStep) -> None:
        nonlocal version
        r = rs.result
        t = _ns(rs.row.at)
        if r.policy_version != version:
            messages.append(summary_of(rs.model(), r.step, r.mean_entropy, r.policy_version, t))
            version = r.policy_version
        messages.append(decision_of(r, rs.observation, t))

    try:
        session = restore_session(stored, store, _NoPlans(), on_step)
    except ApomdpError:
        raise
    except (TypeError, ValueError, KeyError, OverflowError) as e:
        raise StoreError(f"db: session {stored.id} cannot be replayed: {e}") from None
    status = session.status()
    end_time = _ns(stored.steps[-1].at if stored.steps else stored.created)
    last = messages[-2] if len(messages) >= 2 else None
    if not (
        isinstance(last, ModelSummary)
        and last.step == status.steps
        and last.policy_version == status.policy_version
    ):
        messages.append(
            summary_of(
                session.model(), status.steps, status.mean_entropy, status.policy_version, end_time
            )
        )
    note = None
    if session.replay_mismatches:
        note = (
            f"{session.replay_mismatches} replayed actions differ from the log (a re-solve "
            "stopped elsewhere); the logged actions are recorded"
        )
    metadata = {
        "source": "session",
        "scenario": session.scenario.name,
        "actions": json.dumps(list(session.scenario.actions.names)),
        "steps": str(status.steps),
        "replan": "background" if session.background else "sync",
        "clock": "the steps' wall times",
    }
    return Recording(
        stored.id, tuple(session.scenario.space.variables), tuple(messages), metadata, note
    )


def session_recording(db: str | Path, session_id: str) -> Recording:
    """The recording of session ``session_id`` stored in the database at ``db``.

    Raises
    ------
    StoreError
        If the database is missing or unusable, or the session cannot be replayed.
    NotFound
        If the session is not stored there.
    """
    stored = load_stored(db, session_id)
    store = Store(":memory:")  # the replayed session writes nothing; give it no real store
    try:
        return replay_recording(stored, store)
    finally:
        store.close()
