"""Rolling an agent back: what one step of the αPOMDP loop may change, saved to be undone.

:meth:`~apomdp.agent.agent.AlphaPOMDPAgent.checkpoint` saves the attributes a step may change
(:data:`_STEP_STATE`: references, since the agent replaces them and never mutates them), a copy
of the learner and, optionally, the random streams' position, as an :class:`AgentCheckpoint`;
:meth:`~apomdp.agent.agent.AlphaPOMDPAgent.restore` puts them back (e.g. when a step could not
be stored).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from apomdp.learning.learners import TransitionLearner
from apomdp.learning.streams import StreamState

#: The agent attributes a step may change (saved by :meth:`AlphaPOMDPAgent.checkpoint`).
_STEP_STATE = (
    "reward",
    "rewards",
    "steps",
    "last_samples",
    "policy_version",
    "plan_result",
    "belief",
    "observation",
    "_model",
    "_refreshed_for",
    "_reward_version",
    "_planned",
)


@dataclass(frozen=True, eq=False)
class AgentCheckpoint:
    """Everything a step of an agent may change, to undo it (:meth:`AlphaPOMDPAgent.restore`).

    Attributes
    ----------
    state
        The step-state attributes (references: the agent replaces them, never mutates them).
    counts
        A copy of the learner (the one object a step mutates in place).
    streams
        The random streams' position, or ``None`` when they are not saved.
    """

    state: dict[str, Any]
    counts: TransitionLearner
    streams: StreamState | None
