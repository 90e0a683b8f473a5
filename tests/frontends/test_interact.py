import io
import sys
import tomllib

import pexpect

from apomdp.cli.main import main as cli_main
from apomdp.frontends import interact
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store
from tests.conftest import ROOT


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
    assert summary.actions_this_run == 2 and summary.learned_this_run == 1
    assert summary.observed_cells == 1 and summary.top3_share == 0.0
    # quit before reporting the state after the second action: it stays pending
    assert summary.pending_action == status_action(service, sid)
    assert "this run       2 states reported, 2 robot actions, 1 transition learned" in term.text
    assert "summary of session" in term.text and f"--session {sid}" in term.text
    status = service.get(sid)
    assert status.last_observation == (1, 1, 1) and status.steps == 2


def status_action(service, sid):
    status = service.get(sid)
    return status.actions[status.last_action]


def test_iterations_eof_and_resume(service, tmp_path):
    sid = service.create({"scenario": "real", "replan": "sync"})
    first = Terminal(["3", "3", "3"] * 5)
    summary = interact.run(service, sid, iterations=2, read=first.read, write=first.write)
    # two actions, then the state after the second: three reports, two transitions learned
    assert summary.steps == 3 and summary.actions_this_run == 2 and summary.learned_this_run == 2
    assert first.answers == ["3", "3", "3"] * 2
    assert first.text.count("robot: ") == 2 and "robot's next action: " in first.text
    pending = status_action(service, sid)
    assert summary.pending_action == pending
    service.close()
    again = SessionService(Store(tmp_path / "s.db"))
    again.restore([sid])
    term = Terminal(["1", "2", "3"])  # then end of input
    summary = interact.run(again, sid, read=term.read, write=term.write)
    assert (
        "resuming after 3 steps at satisfaction=3, volume=3, distance=3; the robot's pending "
        f"action is {pending}"
    ) in term.text
    assert f"step 4: how is the user after {pending}?" in term.text
    assert (
        f"  learned: satisfaction=3, volume=3, distance=3 --{pending}--> satisfaction=1, "
        "volume=2, distance=3"
    ) in term.lines
    assert summary.steps == 4 and summary.steps_this_run == 1 and summary.samples == 3
    assert summary.learned_this_run == 1 and summary.actions_this_run == 1
    again.close()


def test_one_iteration_learns_the_one_transition(service):
    sid = service.create({"scenario": "real", "replan": "sync"})
    term = Terminal(["1", "1", "1", "3", "3", "3", "2", "2", "2"])
    summary = interact.run(service, sid, iterations=1, read=term.read, write=term.write)
    assert term.answers == ["2", "2", "2"]  # two reports: before and after the one action
    assert summary.steps == 2 and summary.actions_this_run == 1
    assert summary.samples == 1 and summary.learned_this_run == 1
    first = term.lines[next(i for i, x in enumerate(term.lines) if x.startswith("robot: "))]
    action = first.removeprefix("robot: ").split()[0]
    a = service.get(sid).actions.index(action)
    # flat index 9*(s-1) + 3*(v-1) + (d-1): (1, 1, 1) = 0 -> (3, 3, 3) = 26
    assert service.model(sid).cells == ((a, 0, 26, 1),)
    assert "this run       2 states reported, 1 robot action, 1 transition learned" in term.text


def test_quitting_at_the_last_report_leaves_the_last_action_pending(service):
    sid = service.create({"scenario": "real", "replan": "sync"})
    term = Terminal(["1", "1", "1", "2", "2", "2", "q"])
    summary = interact.run(service, sid, iterations=2, read=term.read, write=term.write)
    assert summary.steps == 2 and summary.actions_this_run == 2 and summary.learned_this_run == 1
    assert "robot's next action" not in term.text
    assert summary.pending_action == status_action(service, sid)


COMPANION = ROOT / "examples" / "companion.toml"


def test_labels_as_answers_prompts_and_lines(service):
    spec = tomllib.loads(COMPANION.read_text())
    sid = service.create({"scenario": spec, "replan": "sync"})
    term = Terminal(
        ["3", "normal", "OK", "2", "loudest", "loud", "near", "q"]  # "OK": case-insensitive
    )
    summary = interact.run(service, sid, read=term.read, write=term.write)
    assert term.prompts[:3] == [
        "  satisfaction [1-3]: ",
        "  volume [quiet/normal/loud or 1-3]: ",
        "  distance [near/ok/far or 1-3]: ",
    ]
    assert (
        "  'loudest' is not a level of volume: enter quiet, normal or loud, or a whole number "
        "from 1 to 3 (or q to quit)"
    ) in term.lines
    robot = [x for x in term.lines if x.startswith("robot: ")]
    assert robot[0].endswith("(user at satisfaction=3, volume=normal, distance=ok)")
    assert robot[1].endswith("(user at satisfaction=2, volume=loud, distance=near)")
    action = robot[0].removeprefix("robot: ").split()[0]
    assert (
        f"  learned: satisfaction=3, volume=normal, distance=ok --{action}--> satisfaction=2, "
        "volume=loud, distance=near"
    ) in term.lines
    assert "  last state     satisfaction=2, volume=loud, distance=near" in term.text
    assert summary.learned_this_run == 1
    # (3, normal, ok) = 18 + 3 + 1 = 22 -> (2, loud, near) = 9 + 6 + 0 = 15
    a = service.get(sid).actions.index(action)
    assert service.model(sid).cells == ((a, 22, 15, 1),)
    assert service.get(sid).last_observation == (2, 3, 1)


def test_labels_and_numbers_are_the_same_answers(service):
    spec = tomllib.loads(COMPANION.read_text())
    by_label = service.create({"scenario": spec, "replan": "sync"})
    by_number = service.create({"scenario": spec, "replan": "sync"})
    one = Terminal(["1", "quiet", "far", "3", "normal", "ok"])
    two = Terminal(["1", "1", "3", "3", "2", "2"])
    a = interact.run(service, by_label, iterations=1, read=one.read, write=one.write)
    b = interact.run(service, by_number, iterations=1, read=two.read, write=two.write)
    assert service.model(by_label).cells == service.model(by_number).cells
    assert a.last_state == b.last_state == "satisfaction=3, volume=normal, distance=ok"
    assert a.pending_action == b.pending_action


def test_a_label_that_is_a_quit_word_is_the_label(service):
    spec = {"variables": {"answer": ["q", "r"]}, "actions": ["x", "y"], "values": "answer"}
    sid = service.create({"scenario": spec, "replan": "sync"})
    term = Terminal(["q", "r", "quit"])
    summary = interact.run(service, sid, read=term.read, write=term.write)
    assert term.prompts[0] == "  answer [q/r or 1-2]: "
    assert summary.steps == 2 and summary.learned_this_run == 1
    assert service.get(sid).last_observation == (2,)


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
    answer_state(child, (3, 2, 3))  # the state after the second action
    child.expect_exact("robot's next action: ")
    child.expect_exact(f"summary of session {sid}")
    child.expect(r"this run\s+3 states reported, 2 robot actions, 2 transitions learned")
    child.expect(r"steps\s+3 \(3 in this run\)")
    child.expect(r"counts learned 2 transitions")
    child.expect(pexpect.EOF)
    child.close()
    assert child.exitstatus == 0

    resumed = spawn(["--db", str(db), "--session", sid])
    resumed.expect_exact("resuming after 3 steps")
    answer_state(resumed, (3, 2, 2))
    resumed.expect_exact("robot: ")
    resumed.expect_exact("satisfaction [1-3]: ")
    resumed.sendline("q")
    resumed.expect(r"steps\s+4 \(1 in this run\)")
    resumed.expect(pexpect.EOF)
    resumed.close()
    assert resumed.exitstatus == 0
    svc = SessionService(Store(db))
    svc.restore()
    assert svc.get(sid).steps == 4 and svc.model(sid).samples == 3
    svc.close()


def test_interact_labelled_scenario_in_a_pseudo_terminal(tmp_path):
    db = tmp_path / "people.db"
    child = spawn(["--db", str(db), "--scenario", str(COMPANION), "--iterations", "1"])
    child.expect(r"session ([0-9a-f]{32}) - scenario companion")
    sid = child.match.group(1)
    for prompt, answer in [
        ("satisfaction [1-3]: ", "2"),
        ("volume [quiet/normal/loud or 1-3]: ", "loud"),
        ("distance [near/ok/far or 1-3]: ", "near"),
        ("satisfaction [1-3]: ", "3"),
        ("volume [quiet/normal/loud or 1-3]: ", "2"),
        ("distance [near/ok/far or 1-3]: ", "ok"),
    ]:
        child.expect_exact(prompt)
        child.sendline(answer)
    child.expect_exact("--> satisfaction=3, volume=normal, distance=ok")
    child.expect(r"this run\s+2 states reported, 1 robot action, 1 transition learned")
    child.expect(pexpect.EOF)
    child.close()
    assert child.exitstatus == 0
    svc = SessionService(Store(db))
    svc.restore()
    # (2, loud, near) = 9 + 6 + 0 = 15 -> (3, normal, ok) = 18 + 3 + 1 = 22
    assert [c[1:] for c in svc.model(sid).cells] == [(15, 22, 1)]
    svc.close()


def test_a_new_session_name_creates_it_and_then_resumes_it(tmp_path, capsys, monkeypatch):
    db = str(tmp_path / "x.db")
    monkeypatch.setattr("sys.stdin", io.StringIO("1\n2\n3\nq\n"))
    assert cli_main(["interact", "--db", db, "--session", "alice", "--reward", "svr"]) == 0
    assert "session alice - scenario real" in capsys.readouterr().out
    monkeypatch.setattr("sys.stdin", io.StringIO("q\n"))
    assert cli_main(["interact", "--db", db, "--session", "alice"]) == 0
    out = capsys.readouterr().out
    assert "resuming after 1 steps at satisfaction=1, volume=2, distance=3" in out
    # resuming with options is refused: they belong to the stored session
    assert cli_main(["interact", "--db", db, "--session", "alice", "--reward", "isvr"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--session: resumes a stored session" in err
    assert cli_main(["interact", "--db", db, "--session", "bad id"]) == 2
    assert "--session: must be 1 to 64" in capsys.readouterr().err


def test_a_session_in_a_population_says_what_prior_it_started_from(service):
    first = service.create({"scenario": "reduced", "replan": "sync", "population": "ward"})
    term = Terminal([])
    interact.run(service, first, read=term.read, write=term.write)
    assert term.lines[1] == "population ward: the flat prior (no members yet)"
    for levels in ([1, 1], [2, 2], [3, 1], [1, 3], [2, 1]):
        service.step(first, levels)
    again = service.create({"scenario": "reduced", "replan": "sync", "population": "ward",
                            "population_prior": "pooled"})  # fmt: skip
    term = Terminal([])
    interact.run(service, again, read=term.read, write=term.write)
    assert term.lines[1] == "population ward: prior fit from 1 session (5 steps; pooled)"
    none = service.create({"scenario": "reduced", "population": "ward", "population_prior": "none"})
    term = Terminal([])
    interact.run(service, none, read=term.read, write=term.write)
    assert term.lines[1] == "population ward: joined without its prior"
