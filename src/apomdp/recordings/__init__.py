"""Recordings for robot tools: what a robot did, step by step, as MCAP files.

The MCAP format with ROS 2 message schemas (:mod:`~apomdp.recordings.mcap`: ``/apomdp/decision``
and ``/apomdp/model``, the fields of the ROS 1 messages), a stored session replayed into one
exactly as a restart replays it (:mod:`~apomdp.recordings.sessions`), and one simulated trial
of an experiment's results (:mod:`~apomdp.recordings.trials`). Writing needs the extra
``apomdp[robot]``.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.recordings.mcap import (
        Decision,
        ModelSummary,
        Recording,
        WrittenRecording,
        check_recording_path,
        decision_message,
        encode_recording,
        model_message,
        write_recording,
    )
    from apomdp.recordings.sessions import (
        decision_of,
        load_stored,
        replay_recording,
        session_recording,
        summary_of,
    )
    from apomdp.recordings.trials import (
        learner_of,
        policy_versions,
        schedule_of,
        select_condition,
        trial_recording,
    )

#: Where each public name lives (imported on first use).
_NAMES = {
    "Decision": "apomdp.recordings.mcap",
    "ModelSummary": "apomdp.recordings.mcap",
    "Recording": "apomdp.recordings.mcap",
    "WrittenRecording": "apomdp.recordings.mcap",
    "check_recording_path": "apomdp.recordings.mcap",
    "decision_message": "apomdp.recordings.mcap",
    "decision_of": "apomdp.recordings.sessions",
    "encode_recording": "apomdp.recordings.mcap",
    "learner_of": "apomdp.recordings.trials",
    "load_stored": "apomdp.recordings.sessions",
    "model_message": "apomdp.recordings.mcap",
    "policy_versions": "apomdp.recordings.trials",
    "replay_recording": "apomdp.recordings.sessions",
    "schedule_of": "apomdp.recordings.trials",
    "select_condition": "apomdp.recordings.trials",
    "session_recording": "apomdp.recordings.sessions",
    "summary_of": "apomdp.recordings.sessions",
    "trial_recording": "apomdp.recordings.trials",
    "write_recording": "apomdp.recordings.mcap",
}

__all__ = [
    "Decision",
    "ModelSummary",
    "Recording",
    "WrittenRecording",
    "check_recording_path",
    "decision_message",
    "decision_of",
    "encode_recording",
    "learner_of",
    "load_stored",
    "model_message",
    "policy_versions",
    "replay_recording",
    "schedule_of",
    "select_condition",
    "session_recording",
    "summary_of",
    "trial_recording",
    "write_recording",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
