"""A study through the real service (uvicorn in its own process): the CLI verbs, kill -9 in the
middle of a participant's session, and ``interact`` as a client of the running service."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pexpect
import pytest

from apomdp.client import Client, RequestRejected
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store
from tests.conftest import ROOT, ServerProcess

STUDY = """
name = "lab"
scenario = "real"
seed = 3
[design]
kind = "within"
participants = 2
[session]
steps = 6
[conditions.isvr]
reward = "isvr"
[conditions.svr]
reward = "svr"
[questionnaires.godspeed]
instrument = "godspeed"
per = "participant"
"""
STATES = [[1, 1, 1], [2, 1, 1], [2, 2, 1], [3, 2, 1], [3, 2, 2], [3, 3, 3]]


def apomdp(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "apomdp.cli.main", *args],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip


def _fingerprint(c: Client, sid: str) -> tuple[object, ...]:
    s = c.get(sid)
    return (s["steps"], s["policy_digest"], s["policy_version"], c.model(sid)["cells"])


def test_the_study_verbs_run_a_study_on_a_real_server(launch, tmp_path: Path):
    srv: ServerProcess = launch(tmp_path / "s.db")
    (tmp_path / "lab.toml").write_text(STUDY)
    out = apomdp("study", "create", str(tmp_path / "lab.toml"), "--url", srv.url)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("created study lab: within subjects, conditions isvr, svr")
    again = apomdp("study", "create", str(tmp_path / "lab.toml"), "--url", srv.url)
    assert again.returncode == 2
    assert again.stderr.strip() == (
        "apomdp study: error: name: a study 'lab' exists already (HTTP 409)"
    )
    out = apomdp("study", "enrol", "lab", "P01", "--url", srv.url, "--json")
    assert out.returncode == 0, out.stderr
    p = json.loads(out.stdout)
    assert [s["id"] for s in p["sessions"]] == ["lab.P01.1", "lab.P01.2"]
    assert sorted(p["conditions"]) == ["isvr", "svr"]
    with Client(srv.url) as c:
        for sid in ("lab.P01.1", "lab.P01.2"):
            for s in STATES:
                r = c.step(sid, s)
            assert r.complete
    status = apomdp("study", "status", "lab", "--url", srv.url)
    assert status.returncode == 0 and "1 of 2 participants enrolled" in status.stdout
    assert "P01          done" in status.stdout
    answers = tmp_path / "godspeed.csv"
    answers.write_text("participant," + ",".join(f"i{k}" for k in range(3)) + "\nP01,1,2,3\n")
    bad = apomdp("study", "answers", "lab", str(answers), "--url", srv.url)
    assert bad.returncode == 2 and "unknown column 'i0'" in bad.stderr
    from apomdp.studies.instruments import GODSPEED

    answers.write_text(
        "participant," + ",".join(GODSPEED.items) + "\nP01," + ",".join(["4"] * 24) + "\n"
    )
    good = apomdp("study", "answers", "lab", str(answers), "--url", srv.url)
    assert good.returncode == 0, good.stderr
    assert good.stdout.startswith("imported 1 answer sheets of godspeed into lab")
    export = apomdp("study", "export", "lab", "--url", srv.url, "--out", str(tmp_path / "x"))
    assert export.returncode == 0, export.stderr
    assert "wrote 12 steps of 2 sessions of lab" in export.stdout
    # The same export from the database file (the server still runs: WAL readers are fine).
    by_db = apomdp("study", "export", "lab", "--db", str(srv.db), "--out", str(tmp_path / "y"))
    assert by_db.returncode == 0, by_db.stderr
    assert (tmp_path / "x" / "steps.csv").read_text() == (tmp_path / "y" / "steps.csv").read_text()
    report = apomdp("study", "report", "lab", "--url", srv.url, "--out", str(tmp_path / "r"))
    assert report.returncode == 0, report.stderr
    assert (tmp_path / "r" / "index.html").is_file()
    both = apomdp("study", "export", "lab", "--out", str(tmp_path / "z"))
    assert both.returncode == 2 and "give the service's --url or the database's --db" in both.stderr
    closed = apomdp("study", "close", "lab", "--url", srv.url)
    assert closed.returncode == 0 and closed.stdout.startswith("closed study lab")


def test_kill_9_mid_session_resumes_the_participant_at_the_same_step_and_model(
    launch, tmp_path: Path
):
    db = tmp_path / "s.db"
    srv = launch(db)
    with Client(srv.url) as c:
        c._request("POST", "/v1/studies", {"source": STUDY})
        sid = c.enrol("lab", "P01")["next_session"]
        for s in STATES[:3]:
            c.step(sid, s)
        c.annotate(sid, "before the crash")
        c.override(sid, "volume_up")
        before = _fingerprint(c, sid)
    srv.proc.send_signal(signal.SIGKILL)
    assert srv.proc.wait(10) == -signal.SIGKILL
    srv = launch(db)
    with Client(srv.url) as c:
        assert _fingerprint(c, sid) == before
        ev = c.events(sid)
        assert [e["kind"] for e in ev["events"]] == ["annotation", "override"]
        assert ev["operator"]["pending_override_name"] == "volume_up"
        r = c.step(sid, STATES[3])
        assert r.action_name == "volume_up" and r.explanation and r.explanation["override"]
        rest = [c.step(sid, s) for s in STATES[4:]]
        assert rest[-1].complete
        with pytest.raises(RequestRejected) as e:
            c.step(sid, STATES[0])
        assert e.value.status == 409
        resumed = c.model(sid)["cells"]
    # an uninterrupted twin of the session (same study, same steps and override) agrees
    twin = SessionService(Store(tmp_path / "twin.db"))
    try:
        twin.studies.create(STUDY)
        tid = twin.studies.enrol("lab", "P01").next_session
        assert tid == sid
        for s in STATES[:3]:
            twin.step(tid, s)
        twin.session(tid).set_override("volume_up")
        for s in STATES[3:]:
            twin.step(tid, s)
        assert [list(c) for c in twin.model(tid).cells] == resumed
    finally:
        twin.close()


def test_interact_runs_a_participants_sessions_through_the_service(launch, tmp_path: Path):
    srv = launch(tmp_path / "s.db")
    with Client(srv.url) as c:
        c._request("POST", "/v1/studies", {"source": STUDY})
        first, second = (s["id"] for s in c.enrol("lab", "P02")["sessions"])
    cmd = [sys.executable, "-m", "apomdp.cli.main", "interact", "--url", srv.url,
           "--study", "lab", "--participant", "P02"]  # fmt: skip
    child = pexpect.spawn(cmd[0], cmd[1:], cwd=str(ROOT), encoding="utf-8", timeout=60)
    try:
        child.expect(r"study lab, participant P02, \w+ \(1\)")
        answers = [STATES[0], STATES[1]]
        for state in answers:
            for level in state:
                child.expect(r"\]: ")
                child.sendline(str(level))
        child.expect(r"\]: ")
        child.sendline("u")  # the second report was a typo
        child.expect(r"undone: step 2 is removed")
        for state in STATES[1:]:
            for level in state:
                child.expect(r"\]: ")
                child.sendline(str(level))
        child.expect(r"the session is complete after 6 steps")
        child.expect(r"press Enter to start it, q to stop: ")
        with Client(srv.url) as c:  # the console sees the session meanwhile
            assert c.get(first)["steps"] == 6 and c.get(first)["operator"]["complete"]
            kinds = [e["kind"] for e in c.events(first)["events"]]
            assert kinds == ["undo"]
        child.sendline("")
        child.expect(r"study lab, participant P02, \w+ \(2\)")
        child.expect(r"\]: ")
        child.sendline("q")
        child.expect(pexpect.EOF)
    finally:
        child.close()
    with Client(srv.url) as c:
        assert c.participant("lab", "P02")["next_session"] == second
    wrong = apomdp("interact", "--study", "lab", "--participant", "P02")
    assert wrong.returncode == 2
    assert "--study: serves a participant's session of a running service: give its --url" in (
        wrong.stderr
    )
