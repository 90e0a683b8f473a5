"""The ROS 1 message code: generated from ros/, with the original's identity; what fills it."""

from __future__ import annotations

import hashlib
import io
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from apomdp.errors import ValidationError
from apomdp.frontends.ros1 import NodeNames, decision_fields, model_fields
from apomdp.recordings.mcap import DECISION_MSG, MODEL_MSG
from apomdp.service.errors import Conflict
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store

ROOT = Path(__file__).resolve().parents[2]
GENPY = Path("/usr/lib/genpy")

try:
    import genpy  # noqa: F401

    HAVE_GENPY = (GENPY / "gensrv_py.py").exists()
except ImportError:
    HAVE_GENPY = False
_why = (
    "GENPY NOT AVAILABLE: Debian's python3-genpy is not importable from this Python, so the ROS "
    "message code was not checked (.ci/run checks it in a --system-site-packages venv)"
)
if not HAVE_GENPY and os.environ.get("APOMDP_REQUIRE_ROS") == "1":
    pytest.fail(_why, pytrace=False)
needs_genpy = pytest.mark.skipif(not HAVE_GENPY, reason=_why)


def ros_md5_text(definition: str) -> str:
    """The md5 text of a message of built-in field types (comments and blanks dropped)."""
    lines = [line.split("#", 1)[0].strip() for line in definition.splitlines()]
    return "\n".join(" ".join(line.split()) for line in lines if line)


@needs_genpy
def test_the_checked_in_code_is_what_ros_generate_sh_writes(tmp_path: Path) -> None:
    assert shutil.which("bash")
    subprocess.run([str(ROOT / "ros" / "generate.sh"), str(tmp_path)], check=True, cwd=ROOT)
    for sub in ("srv", "msg"):
        fresh = sorted(p.name for p in (tmp_path / sub).glob("*.py"))
        kept = sorted(p.name for p in (ROOT / "src" / "apomdp" / sub).glob("*.py"))
        assert fresh == kept
        for name in fresh:
            assert (tmp_path / sub / name).read_text() == (
                ROOT / "src" / "apomdp" / sub / name
            ).read_text(), f"src/apomdp/{sub}/{name} is stale: run ros/generate.sh"


@needs_genpy
def test_get_action_has_the_original_type_name_and_md5sum() -> None:
    from apomdp.srv import GetAction, GetActionRequest, GetActionResponse

    assert GetAction._type == "apomdp/GetAction"
    # The ROS md5 of a service: md5 of the request's md5 text followed by the response's.
    assert GetAction._md5sum == hashlib.md5(b"uint16[] observation" + b"uint16 action").hexdigest()
    assert GetActionRequest._md5sum == hashlib.md5(b"uint16[] observation").hexdigest()
    assert GetActionResponse._md5sum == hashlib.md5(b"uint16 action").hexdigest()
    assert GetAction._request_class is GetActionRequest


@needs_genpy
@pytest.mark.parametrize("name", ["Decision", "ModelSummary"])
def test_our_messages_md5_and_wire_round_trip(name: str) -> None:
    import apomdp.msg

    cls = getattr(apomdp.msg, name)
    text = (ROOT / "ros" / "msg" / f"{name}.msg").read_text()
    assert cls._type == f"apomdp/{name}"
    assert cls._md5sum == hashlib.md5(ros_md5_text(text).encode()).hexdigest()
    values = {
        "string": "alice",
        "uint32": 70000,
        "uint16": 4,
        "float64": 0.125,
        "uint16[]": [1, 3, 2],
        "uint32[]": [0, 70000],
        "float64[]": [1.5, 2.0],
        "string[]": ["satisfaction", "volume"],
        "bool": True,
    }
    fields = {f: values[t] for f, t in zip(cls.__slots__, cls._slot_types, strict=True)}
    buf = io.BytesIO()
    cls(**fields).serialize(buf)
    back = cls().deserialize(buf.getvalue())
    assert {f: getattr(back, f) for f in cls.__slots__} == {
        f: (tuple(v) if isinstance(v, list) and not isinstance(v[0], str) else v)
        for f, v in fields.items()
    }


def test_decision_and_model_fields_are_the_services_figures(tmp_path: Path) -> None:
    service = SessionService(Store(tmp_path / "db.sqlite3"))
    try:
        sid = service.create(
            {"scenario": "real", "reward": "isvr", "replan_every": 2, "seed": 5, "replan": "sync"},
            session_id="s-1",
        )
        assert sid == "s-1"
        for obs in ([1, 1, 1], [2, 1, 1], [2, 2, 1], [1, 1, 1]):
            r = service.step(sid, obs)
        d = decision_fields(sid, [1, 1, 1], ["satisfaction", "volume", "distance"], r)
        assert d == {
            "session_id": "s-1",
            "step": 4,
            "observation": [1, 1, 1],
            "variables": ["satisfaction", "volume", "distance"],
            "action": r.action,
            "action_name": r.action_name,
            "reward": r.reward,
            "mean_entropy": r.mean_entropy,
            "policy_version": r.policy_version,
            "override": False,
            "suggested_action": r.action,
            "value_impact": r.explanation.value_impact,
            "info_bonus": r.explanation.info_bonus,
            "top_actions": [r.explanation.actions[a] for a, _ in r.explanation.top],
            "top_values": [v for _, v in r.explanation.top],
            "complete": False,
        }
        assert d["top_actions"][0] == r.action_name and len(d["top_values"]) == 3
        assert d["reward"] == d["value_impact"] + d["info_bonus"]
        status, model = service.get(sid), service.model(sid)
        m = model_fields(status, model)
        # Three transitions learned between flat states (first variable slowest: (2, 1, 1) is
        # 9, (2, 2, 1) is 12), under the actions the session took.
        assert sorted(zip(m["cell_state"], m["cell_next_state"], m["cell_count"], strict=True)) == [
            (0, 9, 1.0),
            (9, 12, 1.0),
            (12, 0, 1.0),
        ]
        assert sorted(m["cell_action"]) == sorted(c[0] for c in model.cells)
        assert (m["step"], m["samples"], m["n_states"], m["n_actions"]) == (4, 3, 27, 5)
        assert m["policy_version"] == status.policy_version == 2  # re-planned after sample 2
        assert m["mean_entropy"] == status.mean_entropy
    finally:
        service.close()


def test_caller_chosen_session_ids_are_checked_and_unique(tmp_path: Path) -> None:
    service = SessionService(Store(tmp_path / "db.sqlite3"))
    try:
        service.create({"scenario": "real"}, session_id="robot.1")
        with pytest.raises(Conflict, match=r"^session: 'robot\.1' exists already$"):
            service.create({"scenario": "real"}, session_id="robot.1")
        with pytest.raises(ValidationError, match="must be 1 to 64 letters"):
            service.create({"scenario": "real"}, session_id="no spaces")
        with pytest.raises(ValidationError, match="must be 1 to 64 letters"):
            service.create({"scenario": "real"}, session_id="x" * 65)
        assert service.store.session_ids() == ["robot.1"]
    finally:
        service.close()


def test_node_names_are_checked() -> None:
    assert NodeNames().namespace == "apomdp"
    assert NodeNames("n", "/robot1/apomdp/").namespace == "robot1/apomdp"
    with pytest.raises(ValidationError, match=r"^node: must be a ROS name"):
        NodeNames("policy-calculator")
    with pytest.raises(ValidationError, match=r"^namespace: must be ROS names"):
        NodeNames("n", "a//b c")


@pytest.mark.parametrize(
    ("name", "text"), [("Decision", DECISION_MSG), ("ModelSummary", MODEL_MSG)]
)
def test_the_ros1_messages_have_the_fields_of_the_recordings_schemas(name: str, text: str) -> None:
    definition = (ROOT / "ros" / "msg" / f"{name}.msg").read_text()
    assert ros_md5_text(definition) == text.strip()
