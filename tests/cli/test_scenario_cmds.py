"""``apomdp scenario`` (text and --json) and ``apomdp simulate`` on a labelled scenario file."""

import json
import re
from pathlib import Path

import pytest

from apomdp.cli.main import main

COMPANION = str(Path(__file__).resolve().parents[2] / "examples" / "companion.toml")
FAST = ["--trials", "4", "--iterations", "8", "--workers", "1"]


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def no_python_reprs(text):
    assert not re.search(r"\(\d+, \d+", text), text  # a tuple of levels
    assert "{'" not in text and "['" not in text and "None" not in text, text


def test_companion_text_shows_labels_parents_and_best_and_worst(capsys):
    code, out, err = run(capsys, "scenario", COMPANION)
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert lines[0] == "name         companion"
    assert "variables    satisfaction  3 levels: 1..3" in lines
    assert "             volume        3 levels: 1=quiet, 2=normal, 3=loud" in lines
    assert "             distance      3 levels: 1=near, 2=ok, 3=far" in lines
    assert "actions      ask_question, move_forward, move_back, volume_up, volume_down (5)" in lines
    assert "parents      satisfaction  <- satisfaction, volume, distance" in lines
    assert "             volume        <- volume" in lines
    i = lines.index('values       10*(distance == "ok") + 3*satisfaction - abs(volume - 2)')
    # V = 10*(distance == ok) + 3*satisfaction - |volume - 2|; ties: higher flat index first
    assert lines[i + 1 : i + 7] == [
        "               best   19  at satisfaction=3, volume=normal, distance=ok",
        "                      18  at satisfaction=3, volume=loud, distance=ok",
        "                      18  at satisfaction=3, volume=quiet, distance=ok",
        "               worst   2  at satisfaction=1, volume=quiet, distance=near",
        "                       2  at satisfaction=1, volume=quiet, distance=far",
        "                       2  at satisfaction=1, volume=loud, distance=near",
    ]
    no_python_reprs(out)


def test_companion_json_adds_labels_and_value_tables(capsys):
    code, out, _ = run(capsys, "scenario", COMPANION, "--json")
    assert code == 0
    info = json.loads(out)
    # the keys from before labels, unchanged
    assert info["variables"] == {"satisfaction": 3, "volume": 3, "distance": 3}
    assert info["n_states"] == 27 and info["weights"] == [1.0]
    assert info["values"] == ['10*(distance == "ok") + 3*satisfaction - abs(volume - 2)']
    assert info["labels"] == {
        "satisfaction": None,
        "volume": ["quiet", "normal", "loud"],
        "distance": ["near", "ok", "far"],
    }
    assert info["parents"] == {
        "satisfaction": ["satisfaction", "volume", "distance"],
        "volume": ["volume"],
        "distance": ["distance"],
    }
    table = info["value_tables"][0]
    assert len(info["value_tables"]) == 1 and len(table) == 27
    # flat index 9*(satisfaction-1) + 3*(volume-1) + (distance-1)
    assert table[:3] == [2.0, 12.0, 2.0]  # satisfaction=1, quiet: near, ok, far
    assert table[4] == 13.0  # 1, normal, ok: 10 + 3 - 0
    assert table[22] == 19.0  # 3, normal, ok
    assert table[26] == 8.0  # 3, loud, far: 0 + 9 - 1
    assert info["rewards"] is None and info["start"] is None


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        (
            "riverswim",
            ["               position=1: left 0.005", "               position=6: right 1"],
        ),
        (
            "chain",
            ["               position=1: a 0.4, b 1.6", "               position=5: a 8.4, b 3.6"],
        ),
        (
            "sixarms",
            [
                "               room=2: arm1 50, arm2 50, arm3 50, arm4 50, arm6 50",
                "               room=7: arm6 6000",
            ],
        ),
    ],
)
def test_benchmarks_print_their_own_rewards(capsys, name, expected):
    code, out, _ = run(capsys, "scenario", name)
    assert code == 0
    assert "random" not in out
    assert "rewards      R(s, a) of a benchmark MDP" in out
    lines = out.splitlines()
    for line in expected:
        assert line in lines, out
    assert lines[-1] == "start        " + ("room=1" if name == "sixarms" else "position=1")
    no_python_reprs(out)
    code, out, _ = run(capsys, "scenario", name, "--json")
    info = json.loads(out)
    assert info["value_tables"] == [] and "random" not in info["values"]
    assert len(info["rewards"]) == info["n_states"]


def test_riverswim_json_rewards(capsys):
    info = json.loads(run(capsys, "scenario", "riverswim", "--json")[1])
    assert info["rewards"][0] == [0.005, 0.0] and info["rewards"][5] == [0.0, 1.0]
    assert info["start"] == [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]


def test_paper_scenarios(capsys):
    code, out, _ = run(capsys, "scenario", "reduced")
    assert code == 0 and "values       random per trial: an integer 1..100" in out
    assert json.loads(run(capsys, "scenario", "reduced", "--json")[1])["values"] == (
        "random per trial (1..100)"
    )
    code, out, _ = run(capsys, "scenario", "real")
    assert "               best   30  at satisfaction=3, volume=3, distance=3" in out
    assert "               worst  10  at satisfaction=1, volume=1, distance=1" in out
    no_python_reprs(out)


def test_simulate_a_labelled_scenario_file(capsys):
    code, out, err = run(capsys, "simulate", "--scenario", COMPANION, "--json", *FAST)
    assert code == 0, err
    data = json.loads(out)
    assert data["scenario"] == "companion" and data["trials"] == 4 and data["iterations"] == 8
    for key in ("cumulative_reward", "top3_percent", "final_entropy", "true_impact"):
        assert len(data[key]) == 2
    code, out, err = run(capsys, "simulate", "--scenario", COMPANION, "--factored", "--json", *FAST)
    assert code == 0, err
    assert json.loads(out)["learning"] == {"factored": True}


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        (
            'actions = ["a"]\n[variables]\nd = ["near", "near"]\n',
            "bad.toml.variables.d: duplicate label 'near'",
        ),
        (
            'actions = ["a"]\nvalues = \'10/(d-2)\'\n[variables]\nd = ["near", "ok"]\n',
            'bad.toml.values[0].expression: "10/(d-2)" divides by zero at d=ok',
        ),
        (
            'actions = ["a"]\nvalues = \'d == "okay"\'\n[variables]\nd = ["near", "ok"]\n',
            "bad.toml.values[0].expression: unknown label 'okay' at 6 for d (labels: near, ok)",
        ),
    ],
)
def test_bad_labelled_files_are_one_line_exit_2(tmp_path, capsys, content, needle):
    path = tmp_path / "bad.toml"
    path.write_text(content)
    for verb in (["scenario", str(path)], ["simulate", "--scenario", str(path), *FAST]):
        code, out, err = run(capsys, *verb)
        assert code == 2 and out == ""
        assert needle in err and len(err.strip().splitlines()) == 1, err


def test_several_functions_show_each_and_the_weighted_sum(tmp_path, capsys):
    path = tmp_path / "two.toml"
    path.write_text(
        'name = "two"\nactions = ["joke", "wait"]\n[variables]\nmood = ["sad", "fine"]\n'
        'energy = 2\n[[values]]\nexpression = "10*mood"\nweight = 0.5\n[[values]]\n'
        "table = [1, 2, 3, 4]\n"
    )
    code, out, _ = run(capsys, "scenario", str(path))
    assert code == 0
    lines = out.splitlines()
    i = lines.index("             V_w = sum of weight x V_k (what the rewards use):")
    # V_w = 0.5 * 10 * mood + table: (sad, 1) 5 + 1, (sad, 2) 5 + 2, (fine, 1) 10 + 3, ...
    assert lines[i + 1 :] == [
        "               states 14  at mood=fine, energy=2",
        "                      13  at mood=fine, energy=1",
        "                       7  at mood=sad, energy=2",
        "                       6  at mood=sad, energy=1",
    ]
    assert "values       V1 (weight 0.5): 10*mood" in lines
    info = json.loads(run(capsys, "scenario", str(path), "--json")[1])
    assert info["value_tables"] == [[10.0, 10.0, 20.0, 20.0], [1.0, 2.0, 3.0, 4.0]]
    assert info["weights"] == [0.5, 1.0] and info["labels"] == {
        "mood": ["sad", "fine"],
        "energy": None,
    }
