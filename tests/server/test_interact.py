import sys

import pexpect
import pytest

from apomdp.cli.main import main as cli_main
from apomdp.server import interact
from apomdp.server.service import SessionService
from apomdp.server.store import Store

from .conftest import ROOT


class Terminal:
    """Scripted answers in, printed lines out."""

    def __init__(self, answers):
        self.answers = list(answers)
        self.prompts = []
        self.lines = []

    def read(self, prompt):
        self.prompts.append(prompt)
        if not self.answers:
            raise EOFError
        return self.answers.pop(0)

    def write(self, line):
        self.lines.append(line)

    @property
    def text(self):
        return "\n".join(self.lines)


@pytest.fixture
def service(tmp_path):
    svc = SessionService(Store(tmp_path / "s.db"))
    yield svc
    svc.close()


def test_loop_validates_answers_learns_and_summarises(service):
    sid = service.create({"scenario": "real", "replan": "sync"})
    term = Terminal(["2", "9", "one", "1", "3", "1", "1", "1", "3", "q"])
    summary = interact.run(service, sid, read=term.read, write=term.write)
    assert term.prompts[:5] == [
        "  satisfaction [1-3]: ",
        "  volume [1-3]: ",
        "  volume [1-3]: ",
        "  volume [1-3]: ",
        "  distance [1-3]: ",
    ]
    assert "'9' is not a level of volume: enter a whole number from 1 to 3" in term.text
    assert "'one' is not a level of volume" in term.text
    assert term.text.count("robot: ") == 2
    assert summary.steps == 2 and summary.steps_this_run == 2 and summary.samples == 1
    assert summary.observed_cells == 1 and summary.top3_share == 0.0
    assert "summary of session" in term.text and f"--session {sid}" in term.text
    status = service.get(sid)
    assert status.last_observation == (1, 1, 1) and status.steps == 2


def test_iterations_eof_and_resume(service, tmp_path):
    sid = service.create({"scenario": "real", "replan": "sync"})
    first = Terminal(["3", "3", "3"] * 5)
    assert interact.run(service, sid, iterations=2, read=first.read, write=first.write).steps == 2
    assert first.answers == ["3", "3", "3"] * 3  # stopped after two actions
    service.close()
    again = SessionService(Store(tmp_path / "s.db"))
    again.restore([sid])
    term = Terminal(["1", "2", "3"])  # then end of input
    summary = interact.run(again, sid, read=term.read, write=term.write)
    assert "resuming after 2 steps" in term.text and "step 3: how is the user now?" in term.text
    assert summary.steps == 3 and summary.steps_this_run == 1 and summary.samples == 2
    again.close()


def spawn(args, **kw):
    return pexpect.spawn(
        sys.executable,
        ["-m", "apomdp.cli.main", "interact", *args],
        cwd=str(ROOT),
        encoding="utf-8",
        timeout=30,
        **kw,
    )


def answer_state(child, levels):
    for name, level in zip(("satisfaction", "volume", "distance"), levels, strict=True):
        child.expect_exact(f"{name} [1-3]: ")
        child.sendline(str(level))


def test_interact_in_a_pseudo_terminal(tmp_path):
    db = tmp_path / "people.db"
    child = spawn(["--db", str(db), "--iterations", "2"])
    child.expect(r"session ([0-9a-f]{32}) - scenario real")
    sid = child.match.group(1)
    child.expect_exact("satisfaction [1-3]: ")
    child.sendline("7")
    child.expect_exact("'7' is not a level of satisfaction")
    answer_state(child, (2, 1, 3))
    child.expect(r"robot: (\w+)")
    assert child.match.group(1) in ("ask_question", "move_forward", "move_back", "volume_up")
    answer_state(child, (3, 1, 3))
    child.expect_exact("robot: ")
    child.expect_exact(f"summary of session {sid}")
    child.expect(r"steps\s+2 \(2 in this run\)")
    child.expect(r"counts learned 1 transitions")
    child.expect(pexpect.EOF)
    child.close()
    assert child.exitstatus == 0

    resumed = spawn(["--db", str(db), "--session", sid])
    resumed.expect_exact("resuming after 2 steps")
    answer_state(resumed, (3, 2, 3))
    resumed.expect_exact("robot: ")
    resumed.expect_exact("satisfaction [1-3]: ")
    resumed.sendline("q")
    resumed.expect(r"steps\s+3 \(1 in this run\)")
    resumed.expect(pexpect.EOF)
    resumed.close()
    assert resumed.exitstatus == 0
    svc = SessionService(Store(db))
    svc.restore()
    assert svc.get(sid).steps == 3 and svc.model(sid).samples == 2
    svc.close()


def test_resuming_an_unknown_session_is_one_line(tmp_path, capsys):
    assert cli_main(["interact", "--db", str(tmp_path / "x.db"), "--session", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "session: no session 'nope' in" in err
