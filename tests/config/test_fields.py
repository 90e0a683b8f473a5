"""The option table: one declaration per knob, the same checks and words on every surface."""

from __future__ import annotations

import dataclasses

import pytest
from fastapi.testclient import TestClient

from apomdp.cli.main import build_parser, main
from apomdp.config import fields
from apomdp.config.fields import BY_NAME, KNOBS, Knob, Surface, knobs
from apomdp.config.kinds import Choice, Flag, Integer, Params, Real
from apomdp.config.options import check_options, cli_name
from apomdp.config.spec import SpecError, parse_spec
from apomdp.errors import ValidationError
from apomdp.http.app import create_app
from apomdp.http.models import session_request_model
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store


def test_every_default_passes_its_own_check_and_names_are_unique():
    assert len({k.name for k in KNOBS}) == len(KNOBS)
    for surface in Surface:
        flags = [k.cli_flag for k in knobs(surface)]
        assert len(set(flags)) == len(flags)
    for k in KNOBS:
        for default in (k.default, k.session_default):
            if default is not None and default != ():
                assert k.kind.check(default, k.name) == default, k.name
        assert k.help and not k.help.endswith("."), k.name


@pytest.mark.parametrize(
    ("kind", "good", "bad", "message"),
    [
        (Integer(1), ["3"], ["0", "x", "2.5"], "must be an integer >= 1, got"),
        (Integer(0, 9), ["9"], ["10"], "must be an integer in 0..9, got"),
        (
            Real(0.0, 1.0, lo_open=True),
            ["1", "0.5"],
            ["0", "nan", "1.5"],
            "must be a number in (0, 1]",
        ),
        (Real(0.0, 1.0, hi_open=True), ["0"], ["1", "inf"], "must be a number in [0, 1), got"),
        (Choice("solver", ("qmdp", "sarsop")), ["qmdp"], ["pomcp"], "unknown solver 'pomcp'"),
    ],
)
def test_kinds_parse_text_and_check_values_with_the_same_words(kind, good, bad, message):
    for text in good:
        assert kind.check(kind.parse(text, "x"), "x") == kind.parse(text, "x")
    for text in bad:
        with pytest.raises(ValidationError) as parsed:
            kind.parse(text, "x")
        assert parsed.value.field == "x" and message in parsed.value.message
    # typed values (TOML, JSON): booleans are never numbers, numbers never names
    with pytest.raises(ValidationError, match=r"got True"):
        kind.check(True, "x")


def test_a_bad_value_reads_the_same_on_the_command_line_in_a_spec_and_over_http(tmp_path, capsys):
    http = TestClient(
        create_app(SessionService(Store(tmp_path / "s.db"))), base_url="http://localhost"
    )
    cases = [("prior", "0", 0), ("window", "0", 0), ("forgetting", "2", 2)]
    for name, text, value in cases:
        with pytest.raises(SystemExit) as exit_:
            main(["simulate", cli_name(name), text, "--trials", "1"])
        assert exit_.value.code == 2
        cli = capsys.readouterr().err.strip().split(f"argument {cli_name(name)}: ", 1)[1]
        with pytest.raises(SpecError) as spec:
            parse_spec(f"[[grid]]\n{name} = {value}\n")
        in_spec = str(spec.value).split(f"grid[0].{name}: ", 1)[1]
        r = http.post("/v1/sessions", json={"scenario": "real", name: value})
        assert r.status_code == 422
        over_http = r.json()["detail"].split(f"{name}: ", 1)[1]
        assert cli == in_spec == over_http, (cli, in_spec, over_http)


def test_an_option_that_cannot_apply_is_refused_everywhere(tmp_path, capsys):
    words = "only applies to solver qmdp with mdp_solver vi"
    assert main(["simulate", "--solver", "sarsop", "--vi-tolerance", "0.01"]) == 2
    assert f"--vi-tolerance: {words}" in capsys.readouterr().err
    with pytest.raises(SpecError, match=f"grid\\[0\\].vi_tolerance: {words}"):
        parse_spec("[[grid]]\nsolver = 'sarsop'\nvi_tolerance = 0.01\n")
    http = TestClient(
        create_app(SessionService(Store(tmp_path / "s.db"))), base_url="http://localhost"
    )
    r = http.post("/v1/sessions", json={"scenario": "real", "vi_tolerance": 0.01})
    assert r.status_code == 422 and r.json()["detail"] == f"vi_tolerance: {words}"
    # Also: vi knobs without value iteration (auto would ignore them), users' knobs.
    for argv, needle in [
        (["--vi-max-iterations", "5"], "--vi-max-iterations: only applies to solver qmdp"),
        (["--support", "2"], "--support: only applies to stochastic or population users"),
        (["--precision", "0.1"], "--precision: only applies to solver sarsop"),
        (["--forgetting-mode", "global"], "--forgetting-mode: only applies with forgetting < 1"),
    ]:
        assert main(["simulate", *argv]) == 2
        assert needle in capsys.readouterr().err


def test_in_a_grid_a_key_applies_where_it_can():
    spec = parse_spec(
        "[[grid]]\nsolver = ['qmdp', 'sarsop']\nmdp_solver = 'vi'\nvi_tolerance = 0.01\n"
        "max_trials = 7\ntrials = 2\niterations = 3\n"
    )
    qmdp, sarsop = (e.condition.planner for e in spec.entries)
    assert qmdp.mdp_solver.tolerance == 0.01 and qmdp.warm_start
    assert sarsop.max_iterations == 7 and sarsop.name == "sarsop"


def test_cold_start_reaches_sarsop_too():
    args = build_parser().parse_args(["simulate", "--solver", "sarsop", "--cold-start"])
    from apomdp.cli.options import condition_from_args

    cond = condition_from_args(args)
    assert cond.planner.name == "sarsop" and cond.planner.warm_start is False


def test_a_knob_declared_once_appears_on_every_surface(monkeypatch):
    knob = Knob("example_knob", Integer(2, 5), 3, "a knob for this test", metavar="K")
    monkeypatch.setattr(fields, "KNOBS", (*fields.KNOBS, knob))
    monkeypatch.setitem(fields.BY_NAME, knob.name, knob)
    # command line: a flag with its help and default, parsed and checked by the table
    help_text = build_parser()._subparsers._group_actions[0].choices["simulate"].format_help()
    assert "--example-knob K" in help_text and "a knob for this test (default: 3)" in help_text
    # spec: a key, checked with the table's words
    parse_spec("[[grid]]\nexample_knob = [2, 5]\ntrials = 1\niterations = 1\n")
    with pytest.raises(SpecError, match=r"grid\[0\]\.example_knob: must be an integer in 2\.\.5"):
        parse_spec("[[grid]]\nexample_knob = 6\n")
    # service: a request field with its range in the schema, checked by the table
    model = session_request_model()
    schema = model.model_json_schema()["properties"]["example_knob"]
    assert schema["minimum"] == 2 and schema["maximum"] == 5 and "a knob" in schema["description"]
    with pytest.raises(ValidationError, match=r"example_knob: must be an integer in 2\.\.5"):
        check_options({"scenario": "real", "example_knob": 9}, Surface.SESSION)


def test_the_request_schema_documents_every_session_knob():
    props = session_request_model().model_json_schema()["properties"]
    # every session knob, and the session's id (not a knob: it names the session)
    assert set(props) == {k.name for k in knobs(Surface.SESSION)} | {"id"}
    for k in knobs(Surface.SESSION):
        assert props[k.name]["description"].startswith(k.help), k.name
        if isinstance(k.kind, Choice):
            assert props[k.name]["enum"] == list(k.kind.allowed())
        if isinstance(k.kind, Real | Integer):
            assert set(k.kind.schema()) <= set(props[k.name]), k.name


def test_switches_and_repeatable_knobs_on_the_command_line():
    kinds = {k.name: k.kind for k in knobs(Surface.CLI)}
    assert isinstance(kinds["factored"], Flag) and isinstance(kinds["params"], Params)
    args = build_parser().parse_args(
        ["simulate", "--factored", "--param", "beta_v=3", "--param", "beta-v=3"]
    )
    assert args.factored is True and args.params == [("beta_v", 3.0), ("beta_v", 3.0)]
    assert build_parser().parse_args(["simulate"]).warm_start is None  # not given
    assert dataclasses.replace(BY_NAME["seed"]).session_default is None


def test_a_solver_knob_reaches_the_solver_from_every_surface(tmp_path):
    """``max_alpha_vectors`` was added as one table entry plus its SARSOP field in build.py."""
    from apomdp.cli.options import condition_from_args
    from apomdp.client.conductor import planner_fields
    from apomdp.config.session import SessionConfig
    from apomdp.config.session_setup import resolve

    args = build_parser().parse_args(
        ["simulate", "--solver", "sarsop", "--max-alpha-vectors", "40"]
    )
    assert condition_from_args(args).planner.max_alpha_vectors == 40
    spec = parse_spec("[[grid]]\nsolver = 'sarsop'\nmax_alpha_vectors = 40\n")
    assert spec.conditions[0].planner.max_alpha_vectors == 40
    cfg = SessionConfig.from_mapping(
        {"scenario": "real", "solver": "sarsop", "max_alpha_vectors": 40}
    )
    planner = resolve(cfg).agent.planner
    assert planner.max_alpha_vectors == 40
    assert planner_fields(planner)["max_alpha_vectors"] == 40  # the conductor sends it
