"""``apomdp export``: sessions and trials to MCAP; every refusal one line and exit code 2."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from apomdp.cli.main import main
from apomdp.config.spec import parse_spec
from apomdp.experiments.grid import run_grid
from apomdp.experiments.results import ResultStore, condition_id
from apomdp.experiments.runner import LocalRunner
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store

ROOT = Path(__file__).resolve().parents[2]
#: A place nobody may create files in, even root (sysfs).
UNWRITABLE = Path("/sys/apomdp-test-output")

ONE = """
[[grid]]
scenario = "reduced"
reward = "isvr"
replan_every = 2
trials = 1
iterations = 6
seed = 3
"""
TWO = """
[[grid]]
scenario = "reduced"
reward = ["svr", "oracle"]
trials = 3
iterations = 5
"""


def run(capsys, *argv):
    try:
        code = main(["export", *(str(a) for a in argv)])
    except SystemExit as e:
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def refused(capsys, *argv):
    code, out, err = run(capsys, *argv)
    assert code == 2, err
    assert out == "" and len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err.rstrip("\n")


def topics(path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        out = {}
        for _, c, _, d in reader.iter_decoded_messages(log_time_order=False):
            out.setdefault(c.topic, []).append(d)
    return out


def make_run(root, text):
    spec = parse_spec(text, "t.toml")
    with LocalRunner(workers=1) as runner, ResultStore(root, {}) as store:
        run_grid(spec.entries, runner, store)
    return [condition_id(c) for c in spec.conditions]


@pytest.fixture(scope="module")
def session_db(tmp_path_factory):
    """A database with one sync session of 6 steps: (db, id, replies)."""
    db = tmp_path_factory.mktemp("db") / "s.db"
    svc = SessionService(Store(db), planner_threads=1)
    sid = svc.create({"scenario": "reduced", "replan": "sync", "replan_every": 2, "seed": 4})
    replies = [svc.step(sid, [1 + k % 3, 1 + (k // 3) % 3]) for k in range(6)]
    svc.close()
    return db, sid, replies


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A run with one condition of one trial, and one with two conditions of three trials."""
    one, two = tmp_path_factory.mktemp("one"), tmp_path_factory.mktemp("two")
    return (one, make_run(one, ONE)), (two, make_run(two, TWO))


def test_export_a_session(capsys, tmp_path, session_db):
    db, sid, replies = session_db
    out = tmp_path / "s.mcap"
    code, stdout, err = run(capsys, sid, "--db", db, "--out", out)
    assert code == 0 and err == ""
    size = out.stat().st_size
    # re-plans after samples 2 and 4: versions 1, 1, 2, 2, 3, 3; a summary at steps 1, 3, 5
    # and the final model (after step 6)
    assert stdout == f"wrote 6 decisions and 4 model summaries of {sid} to {out} ({size} bytes)\n"
    got = topics(out)
    assert [(d.step, d.action, d.reward, d.policy_version) for d in got["/apomdp/decision"]] == [
        (r.step, r.action, r.reward, r.policy_version) for r in replies
    ]
    assert [(m.step, m.policy_version) for m in got["/apomdp/model"]] == [
        (1, 1),
        (3, 2),
        (5, 3),
        (6, 3),
    ]


def test_export_a_session_from_the_default_db_as_json(capsys, tmp_path, session_db, monkeypatch):
    db, sid, _ = session_db
    monkeypatch.setattr("apomdp.service.store.default_db_path", lambda: db)
    out = tmp_path / "s.mcap"
    code, stdout, _ = run(capsys, sid, "--out", out, "--json")
    assert code == 0
    assert json.loads(stdout) == {
        "path": str(out),
        "session_id": sid,
        "decisions": 6,
        "models": 4,
        "bytes": out.stat().st_size,
        "note": None,
    }


def test_export_the_only_trial_of_the_only_condition(capsys, tmp_path, runs):
    (root, (cid,)), _ = runs
    out = tmp_path / "t.mcap"
    code, stdout, err = run(capsys, root, "--out", out)
    assert code == 0 and err == ""
    # versions 1, 1, 2, 2, 3, 3 (re-plans after samples 2 and 4): summaries at steps 1, 3, 5
    # and the final model after the last transition, at step 7
    assert stdout.startswith(f"wrote 6 decisions and 4 model summaries of {cid}/0 to {out} (")
    assert [m.step for m in topics(out)["/apomdp/model"]] == [1, 3, 5, 7]


def test_export_a_trial_with_a_note(capsys, tmp_path, runs):
    _, (root, (_, oracle)) = runs
    out = tmp_path / "t.mcap"
    code, stdout, err = run(capsys, root, "--condition", oracle, "--trial", 2, "--out", out)
    assert code == 0
    assert err == (
        "apomdp export: note: policy versions: 0 (not recorded): oracle skips re-plans while "
        "its planning model is unchanged, which the results do not record\n"
    )
    assert stdout.startswith(f"wrote 5 decisions and 2 model summaries of {oracle}/2 to ")
    assert {d.policy_version for d in topics(out)["/apomdp/decision"]} == {0}


def test_the_help_names_every_option_with_its_default(capsys):
    code, stdout, _ = run(capsys, "--help")
    assert code == 0
    text = " ".join(stdout.split())
    for needle in (
        "--out FILE the MCAP file to write (required)",
        "--db PATH session store of a session id (default: sessions.sqlite3 in the user data "
        "directory, as for 'apomdp serve')",
        "--condition ID condition id of a results directory (default: its only condition)",
        "--trial N trial of the condition, 0-based as the 'trial' column of its data/steps "
        "Parquet file (default: its only trial)",
        "--json print what was written as one JSON object",
    ):
        assert needle in text


def test_refusals(capsys, tmp_path, session_db, runs):
    db, sid, _ = session_db
    (one, _), (two, (svr, oracle)) = runs
    out = tmp_path / "x.mcap"
    e = "apomdp export: error: "
    assert refused(capsys, "nope", "--db", db, "--out", out) == (
        f"{e}session: no session 'nope' in {db}"
    )
    assert refused(capsys, sid, "--db", tmp_path / "none.db", "--out", out) == (
        f"{e}db: no session database at {tmp_path / 'none.db'}"
    )
    assert not (tmp_path / "none.db").exists()
    assert refused(capsys, two, "--condition", "abc", "--out", out) == (
        f"{e}--condition: unknown condition 'abc' in {two} (choose from {svr}, {oracle})"
    )
    assert refused(capsys, two, "--out", out) == (
        f"{e}--condition: required: {two} has 2 conditions ({svr}, {oracle})"
    )
    assert refused(capsys, two, "--condition", svr, "--trial", 3, "--out", out) == (
        f"{e}--trial: must be in 0..2 (condition {svr} has 3 trials), got 3"
    )
    assert refused(capsys, two, "--condition", svr, "--out", out) == (
        f"{e}--trial: required: condition {svr} has 3 trials (0..2)"
    )
    assert refused(capsys, one, "--trial", "-1", "--out", out) == (
        "apomdp export: error: argument --trial: must be an integer >= 0, got -1"
    )
    # the output is checked before any work (even before the unknown session)
    assert refused(capsys, "nope", "--db", db, "--out", tmp_path / "no" / "x.mcap") == (
        f"{e}--out: cannot write {tmp_path / 'no' / 'x.mcap'}: the folder {tmp_path / 'no'} "
        "does not exist"
    )
    assert refused(capsys, sid, "--db", db, "--out", tmp_path) == (
        f"{e}--out: {tmp_path} is a folder, expected a file name"
    )
    assert refused(capsys, sid, "--db", db, "--out", UNWRITABLE / "x.mcap").startswith(
        f"{e}--out: cannot write {UNWRITABLE / 'x.mcap'}: "
    )
    assert refused(capsys, one, "--db", db, "--out", out) == (
        f"{e}--db: applies to a session id; {one} is a directory"
    )
    assert refused(capsys, sid, "--db", db, "--trial", 0, "--out", out) == (
        f"{e}--trial: applies to a results directory; {sid!r} is a session id"
    )
    assert refused(capsys, tmp_path / "gone", "--out", out) == (
        f"{e}SOURCE: {tmp_path / 'gone'} is not a directory (a session id has no '/')"
    )
    assert refused(capsys, tmp_path, "--out", out) == (
        f"{e}results: {tmp_path} has no manifest.json: not a results directory (run 'apomdp run')"
    )
    code, _, err = run(capsys, sid)
    assert code == 2 and err.splitlines()[-1] == (
        "apomdp export: error: the following arguments are required: --out"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing written


def test_the_console_script_exports_a_session(tmp_path, session_db):
    db, sid, _ = session_db
    out = tmp_path / "s.mcap"
    cmd = [sys.executable, "-m", "apomdp.cli.main", "export", sid, "--db", str(db)]
    done = subprocess.run(
        [*cmd, "--out", str(out), "--json"], cwd=ROOT, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["decisions"] == 6 and out.exists()
    bad = subprocess.run(
        [*cmd[:-2], "--db", str(tmp_path / "x.db"), "--out", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2
    assert bad.stderr == f"apomdp export: error: db: no session database at {tmp_path / 'x.db'}\n"
