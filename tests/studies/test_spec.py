"""The study file: the shipped examples parse; every mistake is one line naming its key."""

from __future__ import annotations

from pathlib import Path

import pytest

from apomdp.errors import ValidationError
from apomdp.studies.spec import load_study, parse_study, study_from_json

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "studies"

MINIMAL = """
name = "s1"
scenario = "real"
seed = 3
[design]
kind = "between"
participants = 4
[session]
steps = 10
[conditions.a]
reward = "isvr"
[conditions.b]
reward = "svr"
"""


def test_the_shipped_examples_parse():
    paper = load_study(EXAMPLES / "paper-real-users.toml")
    assert paper.name == "paper-real-users" and paper.design == "between"
    assert paper.condition_names == ("isvr",) and paper.participants == 7
    assert paper.length.steps == 40 and paper.length.minutes == 10.0
    assert paper.questionnaires[0].instrument.name == "godspeed"
    assert paper.questionnaires[0].per == "participant"
    knobs = paper.condition("isvr").knobs
    assert knobs == {"replan": "sync", "solver": "qmdp", "reward": "isvr", "replan_every": 1,
                     "values": "10*satisfaction"}  # fmt: skip
    both = load_study(EXAMPLES / "isvr-vs-svr.toml")
    assert both.block_size == 4 and both.sessions == 1
    within = load_study(EXAMPLES / "within-exploration.toml")
    assert within.design == "within" and within.sessions == 3
    assert within.questionnaires[0].per == "session"
    assert within.questionnaires[0].instrument.reverse == frozenset({"tense", "annoying"})


def test_a_session_config_is_the_conditions_knobs_with_the_studys_scenario_and_seed():
    spec = parse_study(MINIMAL)
    assert spec.block_size == 4  # two conditions: blocks of 2 x 2 by default
    assert spec.session_config("b", 5, 1) == {
        "replan": "sync", "reward": "svr", "scenario": "real", "seed": 3, "spawn_key": [5, 1],
    }  # fmt: skip
    # between subjects, a participant's sessions are all of its condition
    assert all(len(set(spec.assignment(i))) == 1 for i in range(8))


def test_the_stored_form_parses_back_to_the_same_study(tmp_path: Path):
    (tmp_path / "robot.toml").write_text(
        'name = "robot"\nactions = ["wave", "wait"]\n[variables]\nmood = 3\n'
        '[[values]]\nexpression = "mood"\n'
    )
    text = MINIMAL.replace('"real"', '"robot.toml"').replace("seed = 3\n", "")
    (tmp_path / "s.toml").write_text(text)
    spec = load_study(tmp_path / "s.toml")
    assert isinstance(spec.scenario, dict) and spec.scenario["name"] == "robot"
    again = study_from_json(spec.to_json())
    assert again == spec  # the drawn seed and the scenario's content are recorded
    assert [again.assignment(i) for i in range(8)] == [spec.assignment(i) for i in range(8)]


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("[design]", "colour = 1\n[design]"), "colour: unknown key (allowed: name,"),
        (
            ('kind = "between"', 'kind = "mixed"'),
            "design.kind: must be 'between' or 'within', got 'mixed'",
        ),
        (
            ("participants = 4", "participants = 0"),
            "design.participants: must be an integer in 1..10000, got 0",
        ),
        (
            ("participants = 4", "participants = 4\nblock_size = 3"),
            "design.block_size: must be a multiple of 2",
        ),
        (
            ("steps = 10", "stepz = 10"),
            "session.stepz: unknown key (did you mean 'steps'? allowed: steps, minutes)",
        ),
        (("steps = 10", ""), "session: give steps, minutes or both"),
        (("steps = 10", "minutes = -1"), "session.minutes: must be a number in (0, 10080], got -1"),
        (
            ('reward = "svr"', 'reward = "svrr"'),
            "conditions.b.reward: unknown reward 'svrr' (did you mean 'svr'?",
        ),
        (
            ('reward = "svr"', 'reward = "svr"\nreplan_every = -1'),
            "conditions.b.replan_every: must be an integer >= 0, got -1",
        ),
        (
            ('reward = "svr"', 'reward = "svr"\nseed = 1'),
            "conditions.b.seed: is set by the study, not by a condition",
        ),
        (('reward = "svr"', 'reward = "svr"\nvalues = "10*happiness"'), "conditions.b.values:"),
        (('name = "s1"', 'name = "s 1"'), "name: a study's name must be 1 to 32 letters"),
        (('scenario = "real"', 'scenario = "moon"'), "scenario: 'moon' is not a built-in scenario"),
        (
            (
                "[conditions.a]",
                '[conditions.a]\n[questionnaires.q]\ninstrument = "nope"\n[conditions.c]',
            ),
            "questionnaires.q.instrument: unknown",
        ),
        (("seed = 3", "seed = -3"), "seed: must be an integer in 0..9223372036854775807, got -3"),
    ],
)
def test_each_mistake_is_one_line_naming_its_key(edit, message):
    old, new = edit
    assert old in MINIMAL
    with pytest.raises(ValidationError) as e:
        parse_study(MINIMAL.replace(old, new, 1))
    text = str(e.value)
    assert text.startswith(message) or message in text, text
    assert "\n" not in text


def test_within_subjects_needs_two_conditions_and_fits_its_sessions():
    within = MINIMAL.replace('kind = "between"', 'kind = "within"')
    spec = parse_study(within)
    assert spec.sessions == 2 and sorted(spec.assignment(0)) == ["a", "b"]
    with pytest.raises(ValidationError, match=r"^design\.sessions: must be an integer in 2\.\.2"):
        parse_study(within.replace("participants = 4", "participants = 4\nsessions = 3"))
    one = within.replace('[conditions.b]\nreward = "svr"\n', "")
    with pytest.raises(ValidationError, match=r"^design\.kind: within subjects needs at least 2"):
        parse_study(one)
    with pytest.raises(ValidationError, match=r"^design\.block_size: only applies to between"):
        parse_study(within.replace("participants = 4", "participants = 4\nblock_size = 2"))


def test_malformed_toml_and_missing_files_are_one_line(tmp_path: Path):
    with pytest.raises(ValidationError, match=r"^study: study\.toml: invalid TOML"):
        parse_study("name = ")
    with pytest.raises(ValidationError, match=r"^study: file not found: "):
        load_study(tmp_path / "nope.toml")
