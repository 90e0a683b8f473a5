"""Every solve the service runs has a bounded cost (issue 33, item 3): an estimate refuses a
session whose solves cannot end within the budget, naming the knobs; a time limit stops a
running solve; a study whose condition would be refused is refused at its creation."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest
from fastapi.testclient import TestClient

from apomdp.errors import ValidationError
from apomdp.http.app import create_app
from apomdp.service.sessions import SessionService, check_solve_seconds
from apomdp.service.store import Store

RUINOUS = {
    "scenario": "full", "mdp_solver": "vi", "vi_tolerance": 1e-300,
    "vi_max_iterations": 10_000_000, "discount": 0.9999999999, "replan": "sync",
}  # fmt: skip
#: The same with 2,000 sweeps: about a tenth of a second.
MODEST = {**RUINOUS, "vi_max_iterations": 2000}
BIG = {"variables": {"a": 7, "b": 7, "c": 7}, "actions": ["x", "y"], "values": "a + b - c"}


def test_a_ruinous_create_is_refused_at_once_naming_the_knobs(service):
    t0 = time.perf_counter()
    with pytest.raises(ValidationError) as e:
        service.create(RUINOUS, session_id="ruin")
    assert time.perf_counter() - t0 < 2.0  # (it did not start the ten-minute solve)
    assert e.value.field == "vi_max_iterations"
    text = str(e.value)
    assert "\n" not in text and len(text) < 1000
    assert text.startswith("vi_max_iterations: one solve of this session would take about ")
    assert "up to 10000000 sweeps" in text and "discount 0.9999999999" in text
    assert text.endswith("this service allows 30 s per solve (--solve-budget): lower "
                         "vi_max_iterations or discount, or raise vi_tolerance")  # fmt: skip
    assert service.store.session_ids() == [] and service.list() == []  # nothing recorded


def test_the_budget_is_the_services_to_choose(make):
    make("a.db", solve_seconds=1e6).check(RUINOUS)  # admitted by a huge budget
    tight = make("b.db", solve_seconds=1e-6)
    with pytest.raises(ValidationError, match=r'^mdp_solver: .*\(exact policy iteration on 243 '
                       r'states: about 8 evaluations .* use mdp_solver "vi"'):  # fmt: skip
        tight.check({"scenario": "full", "mdp_solver": "pi"})
    # SARSOP observed exactly above 256 states: value iteration to its precision (milliseconds
    # here), stopped by its timeout too; a budget below both names SARSOP's knobs
    make("c.db", solve_seconds=30).check({"scenario": BIG, "solver": "sarsop", "timeout": 60})
    with pytest.raises(ValidationError, match=r"^precision: .*\(SARSOP observed exactly: value "
                       r"iteration: up to \d+ sweeps .* with precision 0.001, discount .*raise "
                       r"precision or lower discount, or set a timeout$"):  # fmt: skip
        make("d.db", solve_seconds=1e-6).check({"scenario": BIG, "solver": "sarsop"})
    with pytest.raises(ValidationError, match=r"^timeout: .*or its timeout of 1e-05 s.*lower "
                       r"timeout$"):  # fmt: skip
        make("e.db", solve_seconds=1e-6).check(
            {"scenario": BIG, "solver": "sarsop", "timeout": 1e-5})
    for bad in (0, -1, 1e7, float("nan"), True, "30"):
        with pytest.raises(ValidationError, match=r"^solve_seconds: must be in"):
            check_solve_seconds(bad)


def test_the_time_limit_stops_every_solve_of_a_restored_session(tmp_path):
    db = tmp_path / "s.db"
    first = SessionService(Store(db))
    sid = first.create(MODEST)
    for state in ([1, 1, 1, 1, 1], [2, 1, 1, 1, 1], [2, 2, 1, 1, 1]):
        first.step(sid, state)
    assert first.get(sid).solve["stopped"] == "max_iterations"  # 2000 sweeps, in full
    first.close()
    again = SessionService(Store(db), solve_seconds=0.005)  # far below one such solve
    try:
        t0 = time.perf_counter()
        assert again.restore() == 1
        assert time.perf_counter() - t0 < 10
        status = again.get(sid)
        assert status.steps == 3 and status.solve["stopped"] == "timeout"
        assert status.solve["iterations"] < 2000
    finally:
        again.close()


def test_a_study_whose_condition_cannot_be_solved_in_time_is_refused(service):
    study = f"""
name = "heavy"
scenario = "full"
[design]
kind = "between"
participants = 2
[session]
steps = 3
[conditions.paper]
reward = "isvr"
[conditions.ruin]
mdp_solver = "vi"
vi_tolerance = 1e-300
vi_max_iterations = {RUINOUS["vi_max_iterations"]}
discount = {RUINOUS["discount"]}
"""
    with pytest.raises(ValidationError) as e:
        service.studies.create(study)
    assert e.value.field == "conditions.ruin.vi_max_iterations"
    assert "--solve-budget" in str(e.value)
    assert service.studies.names() == []


def test_http_answers_a_ruinous_create_422_with_one_line(service):
    with TestClient(create_app(service), base_url="http://localhost") as http:
        r = http.post("/v1/sessions", json=RUINOUS)
        assert r.status_code == 422
        assert r.json()["detail"].startswith("vi_max_iterations: one solve of this session")
        assert http.get("/v1/sessions").json() == {"sessions": []}


@pytest.mark.parametrize("verb", ["serve", "interact"])
@pytest.mark.parametrize("value", ["0", "-3", "nan", "1e7", "soon"])
def test_the_cli_refuses_a_bad_solve_budget_in_one_line(tmp_path, verb, value):
    cmd = [sys.executable, "-m", "apomdp.cli.main", verb, "--db", str(tmp_path / "d"),
           "--solve-budget", value]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "argument --solve-budget: must be" in lines[0], proc.stderr
    assert not (tmp_path / "d").exists()
