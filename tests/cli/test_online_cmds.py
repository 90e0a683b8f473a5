"""``apomdp plan``: POMCP's first decision (why this action) and its simulated return."""

from __future__ import annotations

import json

import pytest

from apomdp.cli.main import main
from tests.paths import BENCHMARKS

TIGER = BENCHMARKS / "Tiger.pomdp"
pytestmark = pytest.mark.skipif(not TIGER.exists(), reason="benchmark folder missing")


def test_plan_prints_the_first_decision_and_the_return(capsys):
    args = ["plan", str(TIGER), "--exploration", "40", "--simulations", "1500"]
    assert main([*args, "--episodes", "8", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["first_action"] == "listen" and out["simulations"] == 1500
    rows = {row["action"]: row for row in out["first_decision"]}
    assert set(rows) == {"listen", "open-left", "open-right"}
    assert sum(row["visits"] for row in rows.values()) == 1500
    assert rows["listen"]["visits"] > rows["open-left"]["visits"]
    assert out["episodes"] == 8 and len(out["return"]) == 2
    assert out["decisions"] >= 8 and out["simulations_per_second"] > 0
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "first      listen (1500 simulations" in text and "visits" in text


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--simulations", "0"], "argument --simulations: must be an integer >= 1, got 0"),
        (["--seconds", "0"], "argument --seconds: must be"),
        (["--exploration", "-1"], "argument --exploration: must be"),
        (["--episodes", "1"], "argument --episodes: must be an integer >= 2, got 1"),
        (["--simulations", "5", "--seconds", "1"], "not allowed with argument"),
    ],
)
def test_bad_options_exit_2_with_one_line(capsys, extra, needle):
    with pytest.raises(SystemExit) as e:
        main(["plan", str(TIGER), *extra])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert needle in err[-1]
