"""Session recordings for robot tools: MCAP files with ROS 2 message schemas.

A recording is what a robot's αPOMDP did, step by step, in a form Foxglove and the ROS 2 tools
(``ros2 bag``, the MCAP CLI) open directly. It is written from plain data (a
:class:`Recording`); where the data comes from is the business of its sources
(:mod:`apomdp.recordings.sessions` for a stored session, :mod:`apomdp.recordings.trials`
for a trial of an experiment run).

The file uses the ``ros2`` profile: schemas in ``ros2msg`` encoding, messages in ``cdr``. Every
field is a primitive (or an array of primitives), so each schema's text is self-contained.
Two channels:

``/apomdp/decision`` (:data:`DECISION_TYPE`), one message per step::

    string session_id        # the session (or "<condition id>/<trial>" for a trial)
    uint32 step              # accepted observations, this one included (1-based)
    uint16[] observation     # the user's state at the step: 1-based levels, in `variables` order
    string[] variables       # the scenario's variable names
    uint16 action            # the action's index
    string action_name
    float64 reward           # the model reward R(s, a) at acting time
    float64 mean_entropy     # the mean transition entropy H(T) at acting time
    uint32 policy_version    # the version of the policy that chose the action (1 = initial;
                             # 0 = not recorded)
    bool override            # an operator chose the action instead of the policy
    uint16 suggested_action  # the policy's own action (the action, where not recorded)
    float64 value_impact     # the action's expected value impact sum P(s'|s,a) V(s') - V(s)
    float64 info_bonus       # what the reward adds to it (ISVR's entropy term, ...)
    string[] top_actions     # the best actions at the belief, best first (empty: not recorded)
    float64[] top_values     # their values Q(b, a)
    bool complete            # the session is complete after this step

``/apomdp/model`` (:data:`MODEL_TYPE`), one message at the first step, one at every step acting
with a new policy version, and one for the final model::

    string session_id
    uint32 step              # the step whose acting-time model this is
    uint32 samples           # transitions integrated
    float64 effective_samples  # total effective count (after forgetting, inside a window)
    float64 mean_entropy     # mean H(T) of this model
    uint32 policy_version    # the acting policy's version (0 = not recorded)
    uint32 n_states
    uint16 n_actions
    float64 prior            # the pseudo-count per cell
    uint16[] cell_action     # the observed cells of the flat effective counts N[a, s, s'],
    uint32[] cell_state      # as parallel arrays (sorted by state, action, next state);
    uint32[] cell_next_state # empty for a factored model, whose counts are not flat cells
    float64[] cell_count

(The comments above are documentation; the schema text stored in the file is the field lines
alone.) Log and publish times are nanoseconds: the step's wall time for a session, a synthetic
clock for a simulated trial (see its source). The file also carries one MCAP metadata record,
``apomdp``, describing the source (:attr:`Recording.metadata`).

Writing needs the optional extra ``apomdp[robot]`` (``mcap``, ``mcap-ros2-support``); importing
this module does not.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from apomdp.errors import MissingExtraError, ValidationError
from apomdp.formats.files import check_output_file, replace_atomically

#: Version tag of the recording layout (in the ``apomdp`` metadata record).
FORMAT = "apomdp-recording/1"
#: Topic and ROS 2 type of the per-step decisions.
DECISION_TOPIC = "/apomdp/decision"
DECISION_TYPE = "apomdp_msgs/msg/Decision"
#: Topic and ROS 2 type of the model summaries.
MODEL_TOPIC = "/apomdp/model"
MODEL_TYPE = "apomdp_msgs/msg/ModelSummary"
#: Name of the MCAP metadata record describing the source.
METADATA_NAME = "apomdp"

#: ``ros2msg`` text of :data:`DECISION_TYPE` (the fields of the ROS 1 message of the same name).
DECISION_MSG = """\
string session_id
uint32 step
uint16[] observation
string[] variables
uint16 action
string action_name
float64 reward
float64 mean_entropy
uint32 policy_version
bool override
uint16 suggested_action
float64 value_impact
float64 info_bonus
string[] top_actions
float64[] top_values
bool complete
"""

#: ``ros2msg`` text of :data:`MODEL_TYPE`.
MODEL_MSG = """\
string session_id
uint32 step
uint32 samples
float64 effective_samples
float64 mean_entropy
uint32 policy_version
uint32 n_states
uint16 n_actions
float64 prior
uint16[] cell_action
uint32[] cell_state
uint32[] cell_next_state
float64[] cell_count
"""

_UINT16 = 0xFFFF
_UINT32 = 0xFFFF_FFFF
_UINT64 = 0xFFFF_FFFF_FFFF_FFFF


@dataclass(frozen=True)
class Decision:
    """One step: what the user's state was and what the robot did.

    Attributes
    ----------
    step
        Accepted observations, this one included (1-based).
    observation
        The user's state at the step: 1-based levels, in the scenario's variable order.
    action, action_name
        The action taken.
    reward
        The model reward ``R(s, a)`` at acting time.
    mean_entropy
        The mean transition entropy ``H(T)`` at acting time.
    policy_version
        The version of the policy that chose the action (1 = the initial one; 0 = not
        recorded).
    time_ns
        Log (and publish) time in nanoseconds.
    override, suggested_action, value_impact, info_bonus, top_actions, top_values
        Why the action won (see :class:`~apomdp.service.views.Explanation`); where it is not
        recorded (a simulated trial): no override, the action itself, zeros and no actions.
    complete
        Whether the session is complete after this step.
    """

    step: int
    observation: tuple[int, ...]
    action: int
    action_name: str
    reward: float
    mean_entropy: float
    policy_version: int
    time_ns: int
    override: bool = False
    suggested_action: int | None = None
    value_impact: float = 0.0
    info_bonus: float = 0.0
    top_actions: tuple[str, ...] = ()
    top_values: tuple[float, ...] = ()
    complete: bool = False


@dataclass(frozen=True)
class ModelSummary:
    """The learned model at one step.

    Attributes
    ----------
    step
        The step whose acting-time model this is.
    samples
        Transitions integrated.
    effective_samples
        Total effective count (equal to ``samples`` without forgetting or a window).
    mean_entropy
        Mean ``H(T)`` of the model.
    policy_version
        The acting policy's version (0 = not recorded).
    n_states, n_actions, prior
        Sizes and the pseudo-count per cell.
    cells
        The observed cells ``(action, state, next_state, count)`` of the flat effective
        counts; empty for a factored model.
    time_ns
        Log (and publish) time in nanoseconds.
    """

    step: int
    samples: int
    effective_samples: float
    mean_entropy: float
    policy_version: int
    n_states: int
    n_actions: int
    prior: float
    cells: tuple[tuple[int, int, int, float], ...]
    time_ns: int


@dataclass(frozen=True)
class Recording:
    """What a recording file holds, in writing order.

    Attributes
    ----------
    session_id
        Written into every message.
    variables
        The scenario's variable names (the order of each observation's levels).
    messages
        Decisions and model summaries, in the order they are written.
    metadata
        The ``apomdp`` metadata record (string keys and values; ``format`` is added).
    note
        Why there are no model summaries (or fewer than usual), or ``None``.
    """

    session_id: str
    variables: tuple[str, ...]
    messages: tuple[Decision | ModelSummary, ...]
    metadata: Mapping[str, str] = field(default_factory=dict)
    note: str | None = None

    @property
    def decisions(self) -> tuple[Decision, ...]:
        """The decisions, in order."""
        return tuple(m for m in self.messages if isinstance(m, Decision))

    @property
    def models(self) -> tuple[ModelSummary, ...]:
        """The model summaries, in order."""
        return tuple(m for m in self.messages if isinstance(m, ModelSummary))


@dataclass(frozen=True)
class WrittenRecording:
    """What :func:`write_recording` wrote.

    Attributes
    ----------
    path
        The file.
    session_id
        The recording's session id.
    decisions, models
        Messages written on each channel.
    bytes
        The file's size.
    note
        The recording's note (why model summaries are missing), or ``None``.
    """

    path: Path
    session_id: str
    decisions: int
    models: int
    bytes: int
    note: str | None = None

    def to_json(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "path": str(self.path),
            "session_id": self.session_id,
            "decisions": self.decisions,
            "models": self.models,
            "bytes": self.bytes,
            "note": self.note,
        }


def _ros2_writer() -> Any:
    try:
        from mcap.writer import CompressionType
        from mcap_ros2.writer import Writer
    except ImportError as e:  # exercised without the extra (tests hide the modules)
        name = "mcap-ros2-support" if (e.name or "").startswith("mcap_ros2") else "mcap"
        raise MissingExtraError(name, "robot", "writing MCAP recordings") from None
    return Writer, CompressionType


def _check(value: int, hi: int, where: str) -> int:
    if isinstance(value, bool) or not 0 <= int(value) <= hi:
        raise ValidationError(where, f"must be an integer in 0..{hi}, got {value!r}")
    return int(value)


def decision_message(
    session_id: str, variables: list[str], d: Decision, where: str = "decision"
) -> dict[str, Any]:
    """The fields of a :data:`DECISION_TYPE` message (also the ROS 1 ``apomdp/Decision``).

    Raises
    ------
    ValidationError
        If a value does not fit its field (named under ``where``).
    """
    if len(d.observation) != len(variables):
        raise ValidationError(
            f"{where}.observation",
            f"has {len(d.observation)} levels for {len(variables)} variables",
        )
    return {
        "session_id": session_id,
        "step": _check(d.step, _UINT32, f"{where}.step"),
        "observation": [
            _check(v, _UINT16, f"{where}.observation[{i}]") for i, v in enumerate(d.observation)
        ],
        "variables": variables,
        "action": _check(d.action, _UINT16, f"{where}.action"),
        "action_name": d.action_name,
        "reward": float(d.reward),
        "mean_entropy": float(d.mean_entropy),
        "policy_version": _check(d.policy_version, _UINT32, f"{where}.policy_version"),
        "override": bool(d.override),
        "suggested_action": _check(
            d.action if d.suggested_action is None else d.suggested_action, _UINT16,
            f"{where}.suggested_action",
        ),
        "value_impact": float(d.value_impact),
        "info_bonus": float(d.info_bonus),
        "top_actions": list(d.top_actions),
        "top_values": [float(v) for v in d.top_values],
        "complete": bool(d.complete),
    }  # fmt: skip


def model_message(session_id: str, m: ModelSummary, where: str = "model") -> dict[str, Any]:
    """The fields of a :data:`MODEL_TYPE` message (also the ROS 1 ``apomdp/ModelSummary``).

    Raises
    ------
    ValidationError
        If a value does not fit its field (named under ``where``).
    """
    n_a = _check(m.n_actions, _UINT16, f"{where}.n_actions")
    n_s = _check(m.n_states, _UINT32, f"{where}.n_states")
    for k, (a, s, s2, _) in enumerate(m.cells):
        if not (0 <= a < n_a and 0 <= s < n_s and 0 <= s2 < n_s):
            raise ValidationError(f"{where}.cells[{k}]", f"is outside {n_a} actions x {n_s} states")
    return {
        "session_id": session_id,
        "step": _check(m.step, _UINT32, f"{where}.step"),
        "samples": _check(m.samples, _UINT32, f"{where}.samples"),
        "effective_samples": float(m.effective_samples),
        "mean_entropy": float(m.mean_entropy),
        "policy_version": _check(m.policy_version, _UINT32, f"{where}.policy_version"),
        "n_states": n_s,
        "n_actions": n_a,
        "prior": float(m.prior),
        "cell_action": [int(c[0]) for c in m.cells],
        "cell_state": [int(c[1]) for c in m.cells],
        "cell_next_state": [int(c[2]) for c in m.cells],
        "cell_count": [float(c[3]) for c in m.cells],
    }


def encode_recording(recording: Recording) -> bytes:
    """The MCAP bytes of a recording (see the module docstring for the layout).

    Raises
    ------
    ValidationError
        If a value does not fit its field (naming it, e.g. ``messages[3].action``).
    MissingExtraError
        Without ``apomdp[robot]``.
    """
    writer_class, compression = _ros2_writer()
    variables = list(recording.variables)
    sid = recording.session_id
    payloads: list[tuple[str, dict[str, Any], int]] = []
    for k, msg in enumerate(recording.messages):  # all checked before anything is encoded
        where = f"messages[{k}]"
        t = _check(msg.time_ns, _UINT64, f"{where}.time_ns")
        if isinstance(msg, Decision):
            payloads.append((DECISION_TOPIC, decision_message(sid, variables, msg, where), t))
        else:
            payloads.append((MODEL_TOPIC, model_message(sid, msg, where), t))
    buffer = io.BytesIO()
    writer = writer_class(buffer, compression=compression.ZSTD)
    schemas = {
        DECISION_TOPIC: writer.register_msgdef(DECISION_TYPE, DECISION_MSG),
        MODEL_TOPIC: writer.register_msgdef(MODEL_TYPE, MODEL_MSG),
    }
    meta = {str(k): str(v) for k, v in recording.metadata.items()}
    writer.add_metadata(METADATA_NAME, {"format": FORMAT, "session_id": sid, **meta})
    sequence = dict.fromkeys(schemas, 0)
    for topic, message, t in payloads:
        sequence[topic] += 1
        writer.write_message(
            topic, schemas[topic], message, log_time=t, publish_time=t, sequence=sequence[topic]
        )
    writer.finish()
    return buffer.getvalue()


def check_recording_path(path: str | Path, field: str = "out") -> Path:
    """Check, before any work, that a recording can be written at ``path``.

    Raises
    ------
    ValidationError
        Naming ``field`` if ``path`` is a folder, its folder is missing or refuses new files.
    """
    p = check_output_file(path, field)
    if p.is_symlink():  # write through the link, as the other outputs do
        p = check_output_file(p.resolve(), field)
    return p


def write_recording(recording: Recording, path: str | Path, field: str = "out") -> WrittenRecording:
    """Write a recording as an MCAP file, atomically (a temporary file and a rename).

    Parameters
    ----------
    recording
        What to write.
    path
        The file (replaced if it exists).
    field
        The option named in errors about ``path`` (e.g. ``"--out"``).

    Returns
    -------
    WrittenRecording
        What was written.

    Raises
    ------
    ValidationError
        If ``path`` cannot be written (nothing is left behind then), or a value does not fit
        its field.
    MissingExtraError
        Without ``apomdp[robot]``.
    """
    target = check_recording_path(path, field)
    data = encode_recording(recording)
    try:
        replace_atomically(target, data)
    except OSError as e:
        raise ValidationError(field, f"cannot write {target}: {e.strerror or e}") from None
    models = recording.models
    return WrittenRecording(
        Path(path),
        recording.session_id,
        len(recording.messages) - len(models),
        len(models),
        len(data),
        recording.note,
    )
