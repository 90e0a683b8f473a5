"""ROS 1 adapter: the session service as the original αPOMDP ``policy_calculator`` node.

The node serves ``<namespace>/get_action`` of type ``apomdp/GetAction``::

    uint16[] observation     # the user's state: 1-based levels, in the scenario's variable order
    ---
    uint16 action            # the action's index

with the original's type name and md5sum, so a robot whose conductor does
``rospy.ServiceProxy("apomdp/get_action", GetAction)`` with a client generated from the
original ``GetAction.srv`` works unchanged. Each call is one :meth:`SessionService.step
<apomdp.service.sessions.SessionService.step>`: learned, committed to the store before the reply
(so a node killed at any point resumes from its database with every answered step), and
published on ``~decision`` (``apomdp/Decision``). The learned model is published, latched, on
``~model`` (``apomdp/ModelSummary``) when the node starts and whenever the acting policy
changes. A malformed observation is answered with a ROS service error naming the field, and
nothing is learned from it.

The adapter holds no learning or planning logic. ``rospy`` (Debian's ``python3-rospy``) lives in
the system Python; it is imported only when the node starts.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import re
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from apomdp.errors import ApomdpError, MissingExtraError, ValidationError
from apomdp.frontends.ports import SessionPort
from apomdp.recordings.mcap import decision_message, model_message
from apomdp.recordings.sessions import decision_of, summary_of
from apomdp.service.views import ModelSnapshot, StepResult

logger = logging.getLogger(__name__)

#: A legal ROS base name.
_ROS_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")

#: How to get ``rospy`` where it is missing.
ROSPY_HINT = (
    "install Debian's ROS 1 client library (apt-get install python3-rospy python3-rosmaster) "
    "and run apomdp from a virtualenv made with /usr/bin/python3 -m venv --system-site-packages"
)


def load_rospy() -> Any:
    """The ``rospy`` module.

    Raises
    ------
    MissingExtraError
        If it is not importable from this Python.
    """
    try:
        import rospy
    except ImportError:
        raise RospyMissing() from None
    return rospy


def rospy_available() -> None:
    """Check that ``rospy`` can be imported, without importing it.

    Raises
    ------
    RospyMissing
        If it cannot.
    """
    if importlib.util.find_spec("rospy") is None:
        raise RospyMissing()


class RospyMissing(MissingExtraError):
    """``rospy`` is not importable (it comes from the system's ROS 1 packages, not PyPI)."""

    def __init__(self) -> None:
        super().__init__("rospy", "ros1", "the ROS 1 node")
        self.args = (f"ros1: rospy is not importable from this Python; {ROSPY_HINT}",)

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class NodeNames:
    """Where the node lives in the ROS graph.

    Attributes
    ----------
    node
        The node's name (default ``policy_calculator``, the original's).
    namespace
        Its namespace (default ``apomdp``): the service is ``/<namespace>/get_action``, the
        topics ``/<namespace>/<node>/decision`` and ``/<namespace>/<node>/model`` (unless
        remapped).
    """

    node: str = "policy_calculator"
    namespace: str = "apomdp"

    def __post_init__(self) -> None:
        if _ROS_NAME.fullmatch(self.node) is None:
            raise ValidationError(
                "node",
                f"must be a ROS name (a letter, then letters, digits or _), got {self.node!r}",
            )
        namespace = self.namespace.strip("/")
        if namespace and not all(_ROS_NAME.fullmatch(p) for p in namespace.split("/")):
            raise ValidationError(
                "namespace",
                f"must be ROS names separated by /, got {self.namespace!r}",
            )
        object.__setattr__(self, "namespace", namespace)


def decision_fields(
    session_id: str, observation: Sequence[int], variables: Sequence[str], r: StepResult
) -> dict[str, Any]:
    """The fields of one ``apomdp/Decision`` message (see ``ros/msg/Decision.msg``): those of
    the recordings' decisions (:func:`~apomdp.recordings.mcap.decision_message`)."""
    return decision_message(session_id, list(variables), decision_of(r, observation, 0))


class _Progress(Protocol):
    """What a model summary needs of a session's status."""

    @property
    def id(self) -> str: ...
    @property
    def steps(self) -> int: ...
    @property
    def mean_entropy(self) -> float: ...
    @property
    def policy_version(self) -> int: ...


def model_fields(status: _Progress, model: ModelSnapshot) -> dict[str, Any]:
    """The fields of one ``apomdp/ModelSummary`` message (see ``ros/msg/ModelSummary.msg``):
    those of the recordings' model summaries (:func:`~apomdp.recordings.mcap.model_message`).

    The cells are the observed cells of the flat counts (none for a factored model).
    """
    summary = summary_of(model, status.steps, status.mean_entropy, status.policy_version, 0)
    return model_message(status.id, summary)


class PolicyNode:
    """The ``get_action`` handler and the node's publishers, over one session.

    Parameters
    ----------
    session
        The session the node serves: of a service in this process, or of a running service
        over HTTP (:mod:`apomdp.frontends.ports`).
    rospy
        The ``rospy`` module (see :func:`load_rospy`).
    names
        Where the node lives (the node must already be initialised under these names).
    """

    def __init__(self, session: SessionPort, rospy: Any, names: NodeNames) -> None:
        from apomdp.msg import Decision, ModelSummary
        from apomdp.srv import GetAction, GetActionResponse

        self.session = session
        self.session_id = session.session_id
        self.names = names
        self._rospy = rospy
        self._response = GetActionResponse
        self._decision_type = Decision
        self._model_type = ModelSummary
        status = session.status()
        self._variables = list(status.space.variables)
        self._version = status.policy_version
        self._lock = threading.Lock()
        self.decisions = rospy.Publisher("~decision", Decision, queue_size=100)
        self.models = rospy.Publisher("~model", ModelSummary, queue_size=2, latch=True)
        self.publish_model()
        self.server = rospy.Service("get_action", GetAction, self.handle)

    def publish_model(self) -> None:
        """Publish the learned model's summary on ``~model`` (latched)."""
        fields = model_fields(self.session.status(), self.session.model())
        self.models.publish(self._model_type(**fields))

    def handle(self, request: Any) -> Any:
        """Answer one ``GetAction`` call: learn, commit, publish, reply with the action.

        A malformed observation (or any refusal of the service: a complete or paused session)
        is raised as a ``rospy.ServiceException`` carrying the one-line message; nothing is
        learned then.
        """
        observation = tuple(int(v) for v in request.observation)
        try:
            r = self.session.step(observation)
        except ApomdpError as e:
            raise self._rospy.ServiceException(str(e)) from None
        self.decisions.publish(
            self._decision_type(**decision_fields(self.session_id, observation, self._variables, r))
        )
        with self._lock:
            changed = r.policy_version != self._version
            self._version = max(self._version, r.policy_version)
        if changed:
            self.publish_model()
        return self._response(action=r.action)


def start_node(
    names: NodeNames, master_uri: str | None = None, remappings: Sequence[str] = ()
) -> Any:
    """Register the node with the ROS master under ``names``; returns ``rospy``.

    Parameters
    ----------
    names
        The node's name and namespace.
    master_uri
        The ROS master (default: ``ROS_MASTER_URI``).
    remappings
        ROS command-line remappings (``name:=value``, e.g. ``__name:=robot_policy``, as
        roslaunch passes them), handed to rospy.

    Notes
    -----
    rospy reads its namespace and master from the environment when it is first imported, so
    this sets ``ROS_NAMESPACE`` (and ``ROS_MASTER_URI`` when ``master_uri`` is given) in this
    process's environment before importing it: call it once, in the process that runs the
    node, from the main thread. rospy's own signal handlers are installed, so SIGINT and
    SIGTERM shut the node down.

    Raises
    ------
    RospyMissing
        If rospy is not importable.
    """
    os.environ["ROS_NAMESPACE"] = f"/{names.namespace}" if names.namespace else "/"
    if master_uri:
        os.environ["ROS_MASTER_URI"] = master_uri
    rospy = load_rospy()
    rospy.init_node(names.node, argv=["apomdp-ros1", *remappings], anonymous=False)
    return rospy


__all__ = [
    "ROSPY_HINT",
    "NodeNames",
    "PolicyNode",
    "RospyMissing",
    "decision_fields",
    "load_rospy",
    "model_fields",
    "rospy_available",
    "start_node",
]
