"""``apomdp ros1`` through a real ROS 1 master: a robot client in its own process, SIGKILL, resume.

Runs where Debian's ROS 1 packages are importable (``rospy``; ``.ci/run`` installs them and runs
this file in a ``--system-site-packages`` venv with ``APOMDP_REQUIRE_ROS=1``, which turns the skip
into a failure). Every test starts its own ``rosmaster`` on a free loopback port.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import xmlrpc.client
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from apomdp.service.sessions import SessionService
from apomdp.service.store import Store

ROOT = Path(__file__).resolve().parents[2]
CLIENT = Path(__file__).with_name("ros1_client.py")
GENPY = Path("/usr/lib/genpy")
#: The original αPOMDP's service definition (apomdp/srv/GetAction.srv), as its robots compiled it.
ORIGINAL_SRV = "uint16[] observation\n---\nuint16 action\n"

try:
    import rospy  # noqa: F401

    HAVE_ROS = shutil.which("rosmaster") is not None
except ImportError:
    HAVE_ROS = False

if not HAVE_ROS:
    why = (
        "ROS 1 NOT AVAILABLE: rospy/rosmaster are not importable from this Python, so the ROS "
        "node tests did not run. Install Debian's python3-rospy python3-rosmaster "
        "python3-rosservice python3-genpy and run them in a venv made with /usr/bin/python3 -m "
        "venv --system-site-packages (.ci/run does)."
    )
    if os.environ.get("APOMDP_REQUIRE_ROS") == "1":
        pytest.fail(why, pytrace=False)
    pytestmark = pytest.mark.skip(reason=why)

CONFIG = ("--scenario", "real", "--reward", "isvr", "--replan-every", "3", "--seed", "11")
SESSION = {"scenario": "real", "reward": "isvr", "replan_every": 3, "seed": 11, "replan": "sync"}
#: Observations of the user's state (the 'real' scenario's satisfaction, volume and distance,
#: 1-based levels), deterministic and varied.
OBSERVATIONS = [[1 + (k * 7 + v * 5) % 3 for v in range(3)] for k in range(12)]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Master:
    uri: str
    env: dict[str, str]
    proc: subprocess.Popen[bytes]


@pytest.fixture
def master(tmp_path: Path) -> Iterator[Master]:
    port = free_port()
    uri = f"http://127.0.0.1:{port}"
    env = {
        **os.environ,
        "ROS_MASTER_URI": uri,
        "ROS_HOME": str(tmp_path / "ros_home"),
        "ROS_HOSTNAME": "127.0.0.1",
    }
    env.pop("ROS_NAMESPACE", None)
    proc = subprocess.Popen(
        ["rosmaster", "--core", "-p", str(port)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 20
    while True:
        try:
            xmlrpc.client.ServerProxy(uri).getSystemState("/test")
            break
        except OSError:
            if time.monotonic() > deadline or proc.poll() is not None:
                proc.kill()
                raise RuntimeError("rosmaster did not start") from None
            time.sleep(0.1)
    yield Master(uri, env, proc)
    proc.terminate()
    proc.wait(10)


@dataclass
class Node:
    proc: subprocess.Popen[str]
    lines: list[str] = field(default_factory=list)


def start_node(master: Master, db: Path, *extra: str, timeout: float = 90.0) -> Node:
    cmd = [sys.executable, "-m", "apomdp.cli.main", "ros1", "--db", str(db), *extra]
    proc = subprocess.Popen(
        cmd, env=master.env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    node = Node(proc)
    ready = threading.Event()

    def drain() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            node.lines.append(line)
            if "apomdp ros1: ready" in line:
                ready.set()
        ready.set()

    threading.Thread(target=drain, daemon=True).start()
    if not ready.wait(timeout) or proc.poll() is not None:
        proc.kill()
        raise RuntimeError("node did not start:\n" + "".join(node.lines))
    return node


def stop(node: Node, sig: int = signal.SIGINT) -> int:
    if node.proc.poll() is None:
        node.proc.send_signal(sig)
    return node.proc.wait(30)


def call(
    master: Master,
    observations: list[list[int]],
    listen: str | None = None,
    pythonpath: Path | None = None,
) -> dict[str, Any]:
    """Run the robot client in its own process; its JSON report."""
    env = dict(master.env)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    cmd = [sys.executable, str(CLIENT), "--observations", json.dumps(observations)]
    if listen:
        cmd += ["--listen", listen]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return dict(json.loads(out.stdout))


def reference(tmp_path: Path, observations: list[list[int]]) -> tuple[list[int], list[Any]]:
    """The same session, in process: the actions, and the learned cells after each step."""
    service = SessionService(Store(tmp_path / "reference.sqlite3"))
    try:
        sid = service.create(SESSION)
        actions, cells = [], [service.model(sid).cells]
        for o in observations:
            actions.append(service.step(sid, tuple(o)).action)
            cells.append(service.model(sid).cells)
        return actions, cells
    finally:
        service.close()


def cells_of(model: dict[str, Any]) -> tuple[tuple[int, int, int, float], ...]:
    """A ModelSummary message's cells, as :attr:`ModelSnapshot.cells`."""
    parts = ("cell_action", "cell_state", "cell_next_state", "cell_count")
    return tuple(zip(*(model[p] for p in parts), strict=True))


def original_client_package(tmp_path: Path) -> Path:
    """A Python path holding ``apomdp.srv`` generated by genpy from the original .srv."""
    src = tmp_path / "original" / "srv"
    src.mkdir(parents=True)
    (src / "GetAction.srv").write_text(ORIGINAL_SRV)
    out = tmp_path / "robot_code"
    pkg = out / "apomdp"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    py = "/usr/bin/python3"
    gen = str(GENPY / "gensrv_py.py")
    subprocess.run(
        [py, gen, "-p", "apomdp", "-o", str(pkg / "srv"), str(src / "GetAction.srv")], check=True
    )
    subprocess.run([py, gen, "--initpy", "-p", "apomdp", "-o", str(pkg / "srv")], check=True)
    return out


def test_a_client_built_from_the_original_srv_gets_the_actions_before_and_after_sigkill(
    master: Master, tmp_path: Path
) -> None:
    db = tmp_path / "robot.sqlite3"
    robot_code = original_client_package(tmp_path)
    want, cells = reference(tmp_path, OBSERVATIONS)

    node = start_node(master, db, *CONFIG, "--session", "alice")
    assert "(new;" in "".join(node.lines)
    first = call(master, OBSERVATIONS[:7], pythonpath=robot_code)
    # The robot's own generated class, not ours, with the original's identity.
    assert Path(first["srv_file"]).is_relative_to(robot_code)
    assert first["type"] == "apomdp/GetAction"
    assert first["md5sum"] == hashlib.md5(b"uint16[] observation" + b"uint16 action").hexdigest()
    assert first["replies"] == want[:7]

    node.proc.send_signal(signal.SIGKILL)
    assert node.proc.wait(10) == -signal.SIGKILL
    node = start_node(master, db, *CONFIG, "--session", "alice")
    assert "resumed at step 7" in "".join(node.lines)
    rest = call(master, OBSERVATIONS[7:], listen="/apomdp/policy_calculator")
    assert rest["replies"] == want[7:]
    # The resumed node's latched model holds the counts of the 7 steps answered before the kill.
    resumed = rest["models"][0]
    assert (resumed["step"], resumed["samples"], resumed["session_id"]) == (7, 6, "alice")
    assert cells_of(resumed) == cells[7]
    # One decision per answered call, as the service computed it.
    got = rest["decisions"]
    assert [d["step"] for d in got] == list(range(8, 13))
    assert [d["observation"] for d in got] == OBSERVATIONS[7:]
    assert [d["action"] for d in got] == want[7:]
    assert all(d["variables"] == ["satisfaction", "volume", "distance"] for d in got)
    assert stop(node) == 0
    # Every step is in the store: rebuilt, the session has the reference's counts.
    service = SessionService(Store(db))
    try:
        service.restore(["alice"])
        assert service.get("alice").steps == len(OBSERVATIONS)
        assert service.model("alice").cells == cells[-1]
    finally:
        service.close()


def test_bad_observations_get_a_service_error_naming_the_field_and_teach_nothing(
    master: Master, tmp_path: Path
) -> None:
    node = start_node(master, tmp_path / "db.sqlite3", *CONFIG)
    try:
        got = call(
            master, [[1, 2], [1, 4, 2], [0, 1, 1], [2, 2, 2]], listen="/apomdp/policy_calculator"
        )
    finally:
        assert stop(node) == 0
    errors = [r["error"] for r in got["replies"][:3]]
    assert errors[0].endswith(
        "observation: expected 3 levels (satisfaction, volume, distance), got 2'"
    )
    assert errors[1].endswith("observation.volume: must be in 1..3, got 4'")
    assert errors[2].endswith("observation.satisfaction: must be in 1..3, got 0'")
    # Nothing was learned from them: the good observation is the session's first step.
    want, _ = reference(tmp_path, [[2, 2, 2]])
    assert got["replies"][3] == want[0]
    assert [(d["step"], d["observation"]) for d in got["decisions"]] == [(1, [2, 2, 2])]


def test_options_that_differ_from_the_stored_session_are_refused(
    master: Master, tmp_path: Path
) -> None:
    db = tmp_path / "db.sqlite3"
    node = start_node(master, db, *CONFIG, "--session", "carol")
    assert stop(node) == 0
    cmd = [sys.executable, "-m", "apomdp.cli.main", "ros1", "--db", str(db), "--session", "carol"]
    out = subprocess.run(
        [*cmd, "--reward", "svr"], env=master.env, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        f"apomdp ros1: error: --reward: session 'carol' in {db} was created with a different "
        "configuration (--reward); leave these out to resume it, or pass a new --session"
    ]


def test_background_replanning_answers_every_call_and_stores_every_step(
    master: Master, tmp_path: Path
) -> None:
    db = tmp_path / "db.sqlite3"
    node = start_node(master, db, *CONFIG, "--background", "--session", "dave")
    try:
        got = call(master, OBSERVATIONS, listen="/apomdp/policy_calculator")
    finally:
        assert stop(node) == 0
    decisions = got["decisions"]
    assert [d["step"] for d in decisions] == list(range(1, len(OBSERVATIONS) + 1))
    assert [d["action"] for d in decisions] == got["replies"]
    versions = [d["policy_version"] for d in decisions]
    assert versions == sorted(versions) and versions[0] == 1
    service = SessionService(Store(db))
    try:
        service.restore(["dave"])
        status = service.get("dave")
        assert (status.steps, status.config["replan"]) == (len(OBSERVATIONS), "background")
        assert status.replay_mismatches == 0
    finally:
        service.close()


@pytest.mark.skipif(shutil.which("roslaunch") is None, reason="roslaunch is not installed")
def test_the_example_launch_file_starts_the_node_with_roslaunch(
    master: Master, tmp_path: Path
) -> None:
    apomdp = Path(sys.executable).with_name("apomdp")
    env = {**master.env, "ROS_PACKAGE_PATH": str(ROOT / "ros")}
    db = tmp_path / "launched.sqlite3"
    launch = subprocess.Popen(
        [
            "roslaunch",
            "apomdp",
            "policy_calculator.launch",
            f"db:={db}",
            "session:=erin",
            "extra:=--replan-every 3 --seed 11",
            f"apomdp:={apomdp}",
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        got = call(master, OBSERVATIONS[:4], listen="/apomdp/policy_calculator")
    finally:
        launch.send_signal(signal.SIGINT)
        log = launch.communicate(timeout=60)[0]
    want, _ = reference(tmp_path, OBSERVATIONS[:4])
    assert got["replies"] == want, log
    assert re.search(r"serving /apomdp/get_action for session erin \(new; ", log), log
    service = SessionService(Store(db))
    try:
        assert service.restore(["erin"]) == 1 and service.get("erin").steps == 4
    finally:
        service.close()


STUDY = """
name = "robot-lab"
scenario = "real"
seed = 4
[design]
kind = "between"
participants = 2
[session]
steps = 5
[conditions.isvr]
reward = "isvr"
replan_every = 2
"""


def test_a_participants_session_through_the_node_as_a_client_of_the_running_service(
    master: Master, tmp_path: Path
) -> None:
    """The node serves P01's study session from a real server process (which alone owns the
    store): same actions as in process, each decision explained, the service sees every step,
    and a step past the session's length is a service error."""
    from apomdp.client import Client
    from tests.conftest import start_server

    srv = start_server(tmp_path / "service.sqlite3")
    try:
        with Client(srv.url) as c:
            c._request("POST", "/v1/studies", {"source": STUDY})
            sid = c.enrol("robot-lab", "P01")["next_session"]
        cmd = [sys.executable, "-m", "apomdp.cli.main", "ros1", "--url", srv.url,
               "--study", "robot-lab", "--participant", "P01"]  # fmt: skip
        proc = subprocess.Popen(cmd, env=master.env, cwd=ROOT, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)  # fmt: skip
        node = Node(proc)
        ready = threading.Event()

        def drain() -> None:
            assert proc.stderr is not None
            for line in proc.stderr:
                node.lines.append(line)
                if "apomdp ros1: ready" in line:
                    ready.set()
            ready.set()

        threading.Thread(target=drain, daemon=True).start()
        assert ready.wait(90) and proc.poll() is None, "".join(node.lines)
        assert "participant P01 of study robot-lab" in "".join(node.lines)
        try:
            got = call(master, OBSERVATIONS[:6], listen="/apomdp/policy_calculator")
        finally:
            assert stop(node) == 0
        replies = got["replies"]
        assert (
            replies[5]["error"].endswith("(5 steps) is reached'")
            and "complete" in replies[5]["error"]
        )
        # the same session in process, stepped alike
        twin = SessionService(Store(tmp_path / "twin.sqlite3"))
        try:
            twin.studies.create(STUDY)
            tid = twin.studies.enrol("robot-lab", "P01").next_session
            want = [twin.step(tid, tuple(o)) for o in OBSERVATIONS[:5]]
        finally:
            twin.close()
        assert replies[:5] == [r.action for r in want]
        decisions = got["decisions"]
        assert [d["step"] for d in decisions] == [1, 2, 3, 4, 5]
        for d, r in zip(decisions, want, strict=True):
            assert r.explanation is not None
            assert d["top_actions"][0] == r.action_name and not d["override"]
            assert d["value_impact"] == r.explanation.value_impact
            assert d["top_values"] == [v for _, v in r.explanation.top]
        assert [d["complete"] for d in decisions] == [False] * 4 + [True]
        with Client(srv.url) as c:
            p = c.participant("robot-lab", "P01")
            assert p["state"] == "done" and p["sessions"][0]["steps"] == 5
            assert c.get(sid)["steps"] == 5
    finally:
        srv.proc.kill()
        srv.proc.wait(10)
