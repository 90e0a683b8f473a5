"""``apomdp ros1``'s command line: checks made before any ROS or database is touched."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from apomdp.cli.front_ends import disagreements
from apomdp.cli.main import main
from apomdp.frontends.ros1 import ROSPY_HINT, NodeNames

HAVE_ROSPY = importlib.util.find_spec("rospy") is not None


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    try:
        code = main(["ros1", *argv])
    except SystemExit as e:  # argparse
        code = int(e.code or 0)
    return code, capsys.readouterr().err


@pytest.mark.skipif(HAVE_ROSPY, reason="rospy is installed here")
def test_without_rospy_the_node_says_how_to_get_it_and_touches_no_database(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    db = tmp_path / "db.sqlite3"
    code, err = run(capsys, "--db", str(db))
    assert code == 2
    assert (
        err == f"apomdp ros1: error: ros1: rospy is not importable from this Python; {ROSPY_HINT}\n"
    )
    assert not db.exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ("--node-name", "policy-calculator"),
            "apomdp ros1: error: --node-name: must be a ROS name (a letter, then letters, "
            "digits or _), got 'policy-calculator'",
        ),
        (
            ("--namespace", "robot 1"),
            "apomdp ros1: error: --namespace: must be ROS names separated by /, got 'robot 1'",
        ),
        (
            ("--session", "alice smith"),
            "apomdp ros1: error: --session: must be 1 to 64 letters, digits, '_', '.' or '-' "
            "(starting with a letter or digit), got 'alice smith'",
        ),
        (
            ("--scenario", "nowhere.toml"),
            "apomdp ros1: error: scenario: file not found: nowhere.toml",
        ),
        (
            ("__name",),
            "apomdp ros1: error: argument NAME:=VALUE: expected a ROS remapping NAME:=VALUE, "
            "got '__name'",
        ),
    ],
)
def test_bad_options_are_one_line_with_exit_code_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: tuple[str, ...], message: str
) -> None:
    db = tmp_path / "db.sqlite3"
    code, err = run(capsys, "--db", str(db), *argv)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith(message), err
    assert not db.exists()


def test_help_text(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["ros1", "--help"])
    assert e.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    assert f"the node's name (default: {NodeNames().node})" in out
    assert f"(default: $ROS_NAMESPACE, as roslaunch sets it, else {NodeNames().namespace})" in out
    assert "--background" in out and "--session ID" in out and "NAME:=VALUE" in out


def test_disagreements_compare_only_what_is_given() -> None:
    stored = {
        "scenario": "real",
        "reward": "isvr",
        "params": {"beta_v": 10.0, "info_weight": 1.0},
        "replan_every": 3,
        "seed": 11,
    }
    assert disagreements(stored, {}) == []
    assert disagreements(stored, {"reward": "isvr", "replan_every": 3, "seed": 11}) == []
    assert disagreements(stored, {"params": {"beta_v": 10}}) == []  # the pinned rest is kept
    assert disagreements(stored, {"params": {"beta_v": 5.0}}) == ["params"]
    assert disagreements(stored, {"reward": "svr", "seed": 11, "replan_every": 1}) == [
        "reward",
        "replan_every",
    ]
    toml_scenario = {"variables": {"a": 2}, "actions": ["x", "y"]}
    assert disagreements({"scenario": toml_scenario}, {"scenario": dict(toml_scenario)}) == []
    assert disagreements({"scenario": "real"}, {"scenario": toml_scenario}) == ["scenario"]
