"""A session's configuration: the option table's session knobs, and the stored form."""

from __future__ import annotations

import pytest

from apomdp.config.session import SessionConfig
from apomdp.errors import ValidationError

#: A configuration as the previous version stored it (every field, nulls for defaults).
STORED_BEFORE = {
    "scenario": "reduced",
    "reward": "beb",
    "solver": "qmdp",
    "replan_every": 1,
    "values": None,
    "replan": "sync",
    "seed": 7,
    "info_weight": None,
    "discount": None,
    "prior": None,
    "params": {"beta_v": 25.0},
    "forgetting": None,
    "forgetting_mode": None,
    "window": None,
    "factored": False,
    "spawn_key": [],
}


def test_a_stored_configuration_of_the_previous_version_still_reads():
    cfg = SessionConfig.from_mapping(STORED_BEFORE)
    assert cfg.reward == "beb" and cfg.seed == 7 and not cfg.background
    assert cfg["discount"] == 0.95 and cfg["prior"] == 1e-3 and cfg["forgetting"] == 1.0
    assert cfg.family().params() == {"beta_v": 25.0, "beta": pytest.approx(1.25)}
    again = SessionConfig.from_mapping(cfg.to_json())
    assert again == cfg


def test_the_stored_form_keeps_what_was_given():
    cfg = SessionConfig.from_mapping({"scenario": "real", "reward": "isvr", "prior": 0.01})
    stored = cfg.to_json()
    assert stored["prior"] == 0.01 and stored["reward"] == "isvr"
    assert stored["discount"] is None and stored["solver"] is None  # defaults, not frozen in
    assert cfg.replace(seed=5).to_json()["seed"] == 5


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ({}, "scenario: required field missing"),
        ({"scenaro": "real"}, "scenaro: unknown key (did you mean 'scenario'?"),
        ({"scenario": "real", "reward": "oracle"}, "reward: oracle plans on the simulated"),
        ({"scenario": "real", "trials": 3}, "trials: unknown key"),  # offline-only knob
        ({"scenario": "real", "timeout": 1.0}, "timeout: only applies to solver sarsop"),
        ({"scenario": "real", "reward": "beb", "params": {"m": 2}}, "params.m: unknown param"),
        ({"scenario": "real", "prior": -1}, "prior: must be a number in (0, 1e+06], got -1"),
    ],
)
def test_bad_configurations_name_the_field(body, message):
    with pytest.raises(ValidationError) as e:
        SessionConfig.from_mapping(body)
    assert str(e.value).startswith(message), str(e.value)
