import logging
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from apomdp.errors import ParseError, ValidationError
from apomdp.formats import PomdpFile, parse_pomdp, read_pomdp, write_pomdp
from apomdp.problem.model import TabularPOMDP
from tests.paths import BENCHMARKS

# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------

needs_benchmarks = pytest.mark.skipif(not BENCHMARKS.is_dir(), reason="benchmark folder missing")

BASE = """\
discount: 0.95
values: reward
states: left mid right
actions: a b
observations: u v
"""
BODY = """\
T: * uniform
O: * uniform
R: * : * : * : * 1
"""


def doc(*lines: str, base: str = BASE) -> str:
    return base + "\n".join(lines) + "\n"


def marked_line(text: str) -> int:
    """The 1-based line carrying the ``# <--`` marker (a comment, ignored by the parser)."""
    for i, line in enumerate(text.splitlines(), start=1):
        if "# <--" in line:
            return i
    raise AssertionError("no marker")


def bits(x: np.ndarray) -> bytes:
    return np.ascontiguousarray(x).tobytes()


def assert_bitwise_equal(m1: TabularPOMDP, m2: TabularPOMDP) -> None:
    for name in ("transitions", "rewards", "observations", "initial_belief"):
        a, b = getattr(m1, name), getattr(m2, name)
        assert a.shape == b.shape, name
        assert bits(a) == bits(b), name
    assert m1.discount == m2.discount
    assert m1.state_names == m2.state_names
    assert m1.action_names == m2.action_names
    assert m1.observation_names == m2.observation_names


def warning_kinds(f: PomdpFile) -> set[str]:
    return {m.group(1) for w in f.warnings if (m := re.search(r":\d+: (T|O|start): ", w))}


# --------------------------------------------------------------------------------------------
# benchmark files
# --------------------------------------------------------------------------------------------

# name -> (S, A, O, discount, kinds of renormalisation warnings)
EXPECTED = {
    "1d.pomdp": (4, 2, 2, 0.75, {"T"}),
    "4x3.95.POMDP": (11, 4, 6, 0.95, set()),
    "4x4.95.POMDP": (16, 4, 2, 0.95, {"start", "T"}),
    "4x5x2.95.POMDP": (39, 4, 4, 0.95, {"start", "T"}),
    "Hallway.pomdp": (60, 5, 21, 0.95, set()),
    "Hallway2.pomdp": (92, 5, 17, 0.95, set()),
    "RockSample_4_4.pomdp": (257, 9, 2, 0.95, set()),
    "RockSample_5_5.pomdp": (801, 10, 2, 0.95, set()),
    "Tiger.pomdp": (2, 3, 2, 0.95, set()),
    "aloha.10.POMDP": (30, 9, 3, 0.999, {"T"}),
    "cheese.95.POMDP": (11, 4, 7, 0.95, set()),
    "concert.POMDP": (2, 3, 2, 1.0, set()),
    "ejs1.POMDP": (3, 4, 2, 1.0, set()),
    "milos-aaai97.POMDP": (20, 6, 8, 0.9, set()),
    "network.POMDP": (7, 4, 2, 0.95, set()),
    "paint.95.POMDP": (4, 4, 2, 0.95, set()),
    "query.s3.POMDP": (27, 3, 3, 0.99, set()),
    "saci-s12-a6-z5.95.POMDP": (12, 6, 5, 0.95, set()),
    "shuttle.95.POMDP": (8, 3, 5, 0.95, set()),
    "stand-tiger.95.POMDP": (4, 4, 4, 0.95, set()),
    "tiger-grid.POMDP": (36, 5, 17, 0.95, set()),
    "tiger.95.POMDP": (2, 3, 2, 0.95, set()),
}
# name -> (line, regex the message must match)
MALFORMED = {
    "parr95.95.pomdp": (16, r"start: unknown state 'first-state'"),
    "mini-hall2.pomdp": (57, r"T: the transition probabilities of action 0, state 12 are missing"),
}
SLOW = {"RockSample_5_5.pomdp"}  # its canonical (dense) text is 26 MB


def benchmark_files() -> list[str]:
    if not BENCHMARKS.is_dir():
        return sorted(EXPECTED)
    return sorted(p.name for p in BENCHMARKS.iterdir() if p.suffix.lower() == ".pomdp")


def well_formed_params() -> list[object]:
    return [
        pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n
        for n in benchmark_files()
        if n not in MALFORMED
    ]


@needs_benchmarks
def test_every_benchmark_file_is_known() -> None:
    assert set(benchmark_files()) == set(EXPECTED) | set(MALFORMED)


@needs_benchmarks
@pytest.mark.parametrize("name", well_formed_params())
def test_benchmark_parses_and_round_trips(name: str) -> None:
    f = read_pomdp(BENCHMARKS / name)
    m = f.model
    n_s, n_a, n_o, gamma, kinds = EXPECTED[name]
    assert (m.n_states, m.n_actions, m.n_observations) == (n_s, n_a, n_o)
    assert m.discount == gamma
    assert f.values_kind == "reward"
    assert f.source == str(BENCHMARKS / name)
    assert warning_kinds(f) == kinds
    assert len(f.warnings) == len(kinds)
    text = write_pomdp(m)
    again = parse_pomdp(text, "canonical")
    assert again.warnings == ()
    assert_bitwise_equal(m, again.model)
    assert write_pomdp(again.model) == text


@needs_benchmarks
@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_malformed_benchmark_is_refused_with_its_line(name: str) -> None:
    line, pattern = MALFORMED[name]
    with pytest.raises(ParseError, match=pattern) as info:
        read_pomdp(BENCHMARKS / name)
    assert info.value.line == line
    assert info.value.field == f"{BENCHMARKS / name}:{line}"
    assert str(info.value).startswith(f"{BENCHMARKS / name}:{line}: ")


@needs_benchmarks
def test_4x4_rounded_rows_are_renormalised_with_a_warning(
    caplog: pytest.LogCaptureFixture,
) -> None:
    with caplog.at_level(logging.WARNING, logger="apomdp.formats.pomdp_file"):
        f = read_pomdp(BENCHMARKS / "4x4.95.POMDP")
    assert any("start: sums to 1.000005; renormalised" in w for w in f.warnings)
    assert any("T: 4 row(s)" in w and "renormalised" in w for w in f.warnings)
    assert [r.getMessage() for r in caplog.records] == list(f.warnings)
    b0 = f.model.b0
    np.testing.assert_allclose(b0[:15], 1 / 15, rtol=1e-12)
    assert b0[15] == 0.0
    assert abs(b0.sum() - 1) < 1e-12
    np.testing.assert_allclose(f.model.transitions.sum(axis=2), 1.0, atol=1e-12)


@needs_benchmarks
@pytest.mark.parametrize("name", ["concert.POMDP", "ejs1.POMDP"])
def test_undiscounted_files_are_accepted(name: str) -> None:
    assert read_pomdp(BENCHMARKS / name).model.discount == 1.0


@needs_benchmarks
def test_tiger_known_numbers() -> None:
    m = read_pomdp(BENCHMARKS / "Tiger.pomdp").model
    assert m.discount == 0.95
    assert m.state_names == ("tiger-left", "tiger-right")
    assert m.action_names == ("listen", "open-left", "open-right")
    assert m.observation_names == ("obs-left", "obs-right")
    np.testing.assert_array_equal(m.rewards, [[-1.0, -100.0, 10.0], [-1.0, 10.0, -100.0]])
    np.testing.assert_array_equal(m.transitions[0], np.eye(2))
    np.testing.assert_array_equal(m.transitions[1:], 0.5)
    np.testing.assert_array_equal(m.Z[0], [[0.85, 0.15], [0.15, 0.85]])
    np.testing.assert_array_equal(m.Z[1:], 0.5)
    np.testing.assert_array_equal(m.b0, [0.5, 0.5])


@needs_benchmarks
def test_ejs1_rewards_depend_on_the_end_state() -> None:
    m = read_pomdp(BENCHMARKS / "ejs1.POMDP").model
    manufacture, examine, inspect, replace = range(4)
    # sum_s' T[a, s, s'] r(s'), with r = (1, 0.5, 0.25) for Manufacture, (0.75, 0.25, 0) Examine
    np.testing.assert_allclose(m.rewards[:, manufacture], [0.9025, 0.475, 0.25], rtol=1e-12)
    np.testing.assert_allclose(m.rewards[:, examine], [0.6525, 0.225, 0.0], atol=1e-12)
    np.testing.assert_array_equal(m.rewards[:, inspect], [-0.5, -1.5, -2.5])
    np.testing.assert_array_equal(m.rewards[:, replace], -2.0)


@needs_benchmarks
def test_concert_rewards_use_indices_and_wildcards() -> None:
    m = read_pomdp(BENCHMARKS / "concert.POMDP").model
    np.testing.assert_array_equal(m.rewards, [[-10.0, 0.0, 0.0], [-10.0, -4.0, 0.0]])
    np.testing.assert_array_equal(m.transitions[0], [[0.9, 0.1], [0.6, 0.4]])


@needs_benchmarks
def test_rocksample_start_and_sparse_entries() -> None:
    m = read_pomdp(BENCHMARKS / "RockSample_4_4.pomdp").model
    assert m.state_names is not None and m.state_names[-1] == "st"
    assert np.count_nonzero(m.b0) == 16
    np.testing.assert_array_equal(m.b0[m.b0 > 0], 0.0625)
    assert m.action_names is not None and m.action_names[0] == "amn"
    s0, north = m.state_names.index("s000000"), m.state_names.index("s010000")
    assert m.transitions[0, s0, north] == 1.0


# --------------------------------------------------------------------------------------------
# names, counts and declarations
# --------------------------------------------------------------------------------------------


def test_counts_give_unnamed_spaces_and_indices() -> None:
    text = """
    discount: 0.5
    states: 3
    actions: 2
    observations: 1
    T: 0 identity
    T: 1 : 2 : 0 1.0
    T: 1 : 0 : 1 1.0
    T: 1 : 1 : 1 1.0
    O: * uniform
    """
    m = parse_pomdp(text).model
    assert m.state_names is None and m.action_names is None and m.observation_names is None
    np.testing.assert_array_equal(m.transitions[1], [[0, 1, 0], [0, 1, 0], [1, 0, 0]])
    np.testing.assert_array_equal(m.Z, 1.0)
    np.testing.assert_array_equal(m.rewards, 0.0)
    assert parse_pomdp(text).values_kind == "reward"


def test_names_and_indices_can_be_mixed() -> None:
    text = doc(
        "T: * identity",
        "T: b : 0 : 0 0.0",
        "T: 1 : left : 2 1.0",
        "O: * : * : u 1.0",
        "O: 0 : mid : v 1.0",
        "O: a : 1 : 0 0.0",
    )
    m = parse_pomdp(text).model
    assert m.state_names == ("left", "mid", "right")
    assert m.action_names == ("a", "b")
    assert m.observation_names == ("u", "v")
    np.testing.assert_array_equal(m.transitions[1], [[0, 0, 1], [0, 1, 0], [0, 0, 1]])
    np.testing.assert_array_equal(m.Z[0], [[1, 0], [0, 1], [1, 0]])
    np.testing.assert_array_equal(m.Z[1], [[1, 0], [1, 0], [1, 0]])


def test_entries_may_span_lines_share_lines_and_carry_comments() -> None:
    text = (
        "# a comment\ndiscount: 0.9 values: cost states: 2 actions: 1 # trailing\n"
        "observations:\n 1\nT: 0\n 0.5 0.5 # row one\n 0.25\n 0.75\n"
        "O: 0 uniform R: 0 : * :\n * : * 3\n"
    )
    f = parse_pomdp(text)
    m = f.model
    assert f.values_kind == "cost"
    np.testing.assert_array_equal(m.transitions[0], [[0.5, 0.5], [0.25, 0.75]])
    np.testing.assert_array_equal(m.rewards, [[-3.0], [-3.0]])


def test_windows_line_ends_keep_line_numbers() -> None:
    text = doc(BODY, "T: a : nowhere : left 1.0  # <--")
    with pytest.raises(ParseError) as info:
        parse_pomdp(text.replace("\n", "\r\n"))
    assert info.value.line == marked_line(text)


def test_discount_one_is_accepted() -> None:
    assert parse_pomdp(doc(BODY, base=BASE.replace("0.95", "1"))).model.discount == 1.0


def test_values_cost_negates_rewards() -> None:
    reward = parse_pomdp(doc(BODY, "R: a : mid : * : * 4")).model.rewards
    cost = parse_pomdp(doc(BODY, "R: a : mid : * : * 4", base=BASE.replace("reward", "cost")))
    assert cost.values_kind == "cost"
    np.testing.assert_array_equal(cost.model.rewards, -reward)
    np.testing.assert_array_equal(cost.model.rewards[:, 0], [-1.0, -4.0, -1.0])


# --------------------------------------------------------------------------------------------
# start
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("lines", "expected"),
    [
        ([], [1 / 3, 1 / 3, 1 / 3]),
        (["start: 0.2 0.3 0.5"], [0.2, 0.3, 0.5]),
        (["start:", "0.2", "0.3 0.5"], [0.2, 0.3, 0.5]),
        (["start: uniform"], [1 / 3, 1 / 3, 1 / 3]),
        (["start: mid"], [0.0, 1.0, 0.0]),
        (["start: 2"], [0.0, 0.0, 1.0]),
        (["start: left right"], [0.5, 0.0, 0.5]),
        (["start include: left right"], [0.5, 0.0, 0.5]),
        (["start include: 0 2 2"], [0.5, 0.0, 0.5]),
        (["start exclude: mid"], [0.5, 0.0, 0.5]),
        (["start exclude: 0"], [0.0, 0.5, 0.5]),
        (["start: left", "start: 0 0 1"], [0.0, 0.0, 1.0]),
    ],
)
def test_start_forms(lines: list[str], expected: list[float]) -> None:
    b0 = parse_pomdp(doc(*lines, BODY)).model.b0
    np.testing.assert_array_equal(b0, expected)


def test_start_may_come_before_the_states() -> None:
    text = "start: 1\ndiscount: 0.9\nstates: 2\nactions: 1\nobservations: 1\nT: 0 identity\n"
    text += "O: 0 uniform\n"
    np.testing.assert_array_equal(parse_pomdp(text).model.b0, [0.0, 1.0])


# --------------------------------------------------------------------------------------------
# T and O: forms, wildcards, override order
# --------------------------------------------------------------------------------------------


def test_transition_forms_and_override_order() -> None:
    text = doc(
        "T: * uniform",  # every row 1/3
        "T: a : left : * 0.0",  # wildcard point: row (a, left) zero ...
        "T: a : left : right 1.0",  # ... then one cell
        "T: * : mid",  # row for both actions
        "0 1 0",
        "T: b : mid : left 0.5",  # specific cells after a wildcard row override it
        "T: b : mid : mid 0.5",
        "T: * : right : * 0.0",
        "T: * : right : left 1.0",
        "O: * uniform",
    )
    m = parse_pomdp(text).model
    third = 1 / 3
    np.testing.assert_array_equal(m.transitions[0], [[0, 0, 1], [0, 1, 0], [1, 0, 0]])
    np.testing.assert_array_equal(
        m.transitions[1], [[third, third, third], [0.5, 0.5, 0], [1, 0, 0]]
    )


def test_a_later_wildcard_overrides_earlier_specific_entries() -> None:
    text = doc(
        "T: a identity",
        "T: b : left : mid 1.0",
        "T: b : mid : mid 1.0",
        "T: b : right : mid 1.0",
        "T: * : left",  # replaces row left of both a and b
        "0.5 0.5 0",
        "O: * uniform",
    )
    m = parse_pomdp(text).model
    np.testing.assert_array_equal(m.transitions[:, 0], [[0.5, 0.5, 0], [0.5, 0.5, 0]])
    np.testing.assert_array_equal(m.transitions[0, 1:], np.eye(3)[1:])
    np.testing.assert_array_equal(m.transitions[1, 1:], [[0, 1, 0], [0, 1, 0]])


def test_row_uniform_and_matrix_identity() -> None:
    text = doc("T: a identity", "T: b : * uniform", "O: * uniform")
    m = parse_pomdp(text).model
    np.testing.assert_array_equal(m.transitions[0], np.eye(3))
    np.testing.assert_array_equal(m.transitions[1], 1 / 3)


def test_observation_forms() -> None:
    text = doc(
        "T: * identity",
        "O: a : * : u 1.0",  # single entries with a wildcard end state
        "O: b",  # full S x O matrix
        "0.1 0.9",
        "0.2 0.8",
        "0.3 0.7",
        "O: b : right",  # one row replaced
        "uniform",
    )
    m = parse_pomdp(text).model
    np.testing.assert_array_equal(m.Z[0], [[1, 0], [1, 0], [1, 0]])
    np.testing.assert_array_equal(m.Z[1], [[0.1, 0.9], [0.2, 0.8], [0.5, 0.5]])


def test_observation_identity_needs_as_many_observations_as_states() -> None:
    square = BASE.replace("observations: u v", "observations: 3")
    m = parse_pomdp(doc("T: * identity", "O: * identity", base=square)).model
    np.testing.assert_array_equal(m.Z[1], np.eye(3))
    text = doc("T: * identity", "O: * identity  # <--")
    with pytest.raises(ParseError, match=r"expected 6 numbers \(a 3 x 2 block\) or 'uniform'"):
        parse_pomdp(text)


# --------------------------------------------------------------------------------------------
# rewards
# --------------------------------------------------------------------------------------------

SMALL = """\
discount: 0.9
states: x y
actions: go
observations: u v
T: go
0.25 0.75
0.5 0.5
O: go
0.1 0.9
0.6 0.4
R: go : * : * : * 1
"""


def test_reward_depending_on_end_state_and_observation() -> None:
    text = SMALL + "R: go : x : y : v 5\nR: go : y\n2 3\n4 6\n"
    r = parse_pomdp(text).model.rewards
    # x: 0.25 * (0.1 * 1 + 0.9 * 1) + 0.75 * (0.6 * 1 + 0.4 * 5)
    # y: 0.5 * (0.1 * 2 + 0.9 * 3) + 0.5 * (0.6 * 4 + 0.4 * 6)
    np.testing.assert_allclose(r[:, 0], [2.2, 3.85], rtol=1e-14)


def test_reward_row_form_and_later_constant_override() -> None:
    text = SMALL + "R: go : x : y : v 5\nR: go : x : x\n7 8\nR: go : y\n2 3\n4 6\n"
    text += "R: go : y : * : * 10\n"
    r = parse_pomdp(text).model.rewards
    # x: 0.25 * (0.1 * 7 + 0.9 * 8) + 0.75 * (0.6 * 1 + 0.4 * 5); y: constant again, exact
    np.testing.assert_allclose(r[0, 0], 3.925, rtol=1e-14)
    assert r[1, 0] == 10.0


def test_reward_constant_over_end_states_is_exact() -> None:
    # 0.1 is not exactly representable; the expectation would round, the constant must not
    text = SMALL.replace("R: go : * : * : * 1", "R: go : * : * : * 0.1")
    assert parse_pomdp(text).model.rewards[0, 0] == 0.1
    spelled_out = SMALL + "R: go : x\n0.1 0.1\n0.1 0.1\n"
    assert parse_pomdp(spelled_out).model.rewards[0, 0] == 0.1


def test_reward_wildcard_action_with_end_state_dependence() -> None:
    text = doc("T: * identity", "O: * uniform", "R: * : * : right : * 6", "R: b : left : * : * 1")
    r = parse_pomdp(text).model.rewards
    np.testing.assert_array_equal(r, [[0.0, 1.0], [0.0, 0.0], [6.0, 6.0]])


# --------------------------------------------------------------------------------------------
# renormalisation
# --------------------------------------------------------------------------------------------


def test_slightly_off_rows_are_renormalised_with_a_warning(
    caplog: pytest.LogCaptureFixture,
) -> None:
    text = doc(BODY, "T: a : mid  # <--", "0.5 0.5 0.00005", "start: 0.5 0.5 0.00002")
    with caplog.at_level(logging.WARNING, logger="apomdp.formats.pomdp_file"):
        f = parse_pomdp(text, "x.pomdp")
    row = np.array([0.5, 0.5, 0.00005])
    np.testing.assert_array_equal(f.model.transitions[0, 1], row / row.sum())
    line = marked_line(text)
    assert f.warnings == (
        f"x.pomdp:{line + 2}: start: sums to 1.00002; renormalised",
        f"x.pomdp:{line}: T: 1 row(s) summed to within 0.0001 of 1 and were renormalised "
        "(worst: action 'a', state 'mid', sum 1.00005)",
    )
    assert [r.getMessage() for r in caplog.records] == list(f.warnings)


def test_rows_within_the_model_tolerance_are_kept_as_written() -> None:
    f = parse_pomdp(doc(BODY, "T: a : mid", "0.5 0.5 0.0000001"))
    assert f.warnings == ()
    np.testing.assert_array_equal(f.model.transitions[0, 1], [0.5, 0.5, 0.0000001])


# --------------------------------------------------------------------------------------------
# malformed input: every error is a ParseError at the right line
# --------------------------------------------------------------------------------------------

MALFORMED_CASES = [
    ("unknown state", [BODY, "T: a : nowhere : left 1.0  # <--"], r"unknown state 'nowhere'"),
    ("unknown action", [BODY, "O: c : left : u 1.0  # <--"], r"unknown action 'c'"),
    ("unknown observation", [BODY, "O: a : left : w 1.0  # <--"], r"unknown observation 'w'"),
    ("index out of range", [BODY, "T: a : 5 : 0 1.0  # <--"], r"state index 5 out of range"),
    (
        "truncated matrix",
        ["T: a  # <--", "1 0 0", "0 1 0", "O: * uniform"],
        r"T: expected 9 numbers \(a 3 x 3 block\) or 'uniform' or 'identity', got 6",
    ),
    ("short row", [BODY, "O: a : mid  # <--", "0.5"], r"expected 2 numbers \(a 2 block\)"),
    (
        "bad number",
        ["T: * uniform", "T: a", "1 0 0", "0 1 0", "0.5 abc 0.5  # <--", "O: * uniform"],
        r"expected a number, got 'abc'",
    ),
    ("not finite", [BODY, "R: a : left : * : * nan  # <--"], r"expected a value, got 'nan'"),
    ("two values", [BODY, "T: a : left : mid 0.5 0.5  # <--"], r"expected one probability"),
    (
        "row sum off",
        ["T: * uniform", "T: b : mid  # <--", "0.3 0.3 0.3", "O: * uniform"],
        r"T: the transition probabilities of action 'b', state 'mid' sum to 0.9, expected 1",
    ),
    (
        "row sum off, last writer",
        [BODY, "T: a : left : * 0.0", "T: a : left : left 0.5", "T: a : left : mid 0.4  # <--"],
        r"state 'left' sum to 0.9,",
    ),
    (
        "first bad row in file order",
        [
            "T: * uniform",
            "T: b : right  # <--",
            ".3 .3 .3",
            "T: a : left",
            ".2 .2 .2",
            "O: * uniform",
        ],
        r"action 'b', state 'right' sum to 0.9",
    ),
    (
        "observation sum off",
        ["T: * uniform", "O: * uniform", "O: b : right : v 0.1  # <--"],
        r"O: the observation probabilities of action 'b', end state 'right' sum to 0.6",
    ),
    (
        "missing transitions",
        ["T: * : left : left 1.0", "T: * : mid : mid 1.0  # <--", "O: * uniform"],
        r"T: the transition probabilities of action 'a', state 'right' are missing",
    ),
    (
        "negative probability",
        ["T: * uniform", "T: a : mid  # <--", "1.5 -0.5 0", "O: * uniform"],
        r"T: negative probability for action 'a', state 'mid'",
    ),
    ("unknown keyword", [BODY, "reset: 1  # <--"], r"unknown keyword 'reset'"),
    ("unknown keyword in data", ["T: * identity", "O: a", "1 0", "foo: 3  # <--"], r"'foo'"),
    ("too many fields", [BODY, "T: a : left : mid : u 1.0  # <--"], r"too many ':' fields"),
    ("empty field", [BODY, "T: a : : mid 1.0  # <--"], r"expected start state before ':'"),
    ("missing field", [BODY, "T: a :  # <--"], r"expected start state"),
    ("reward without state", [BODY, "R: a 1.0  # <--"], r"R: <action> : <start state>"),
    ("start unknown state", [BODY, "start: left nowhere  # <--"], r"unknown state 'nowhere'"),
    (
        "start too short",
        [BODY, "start: 0.5 0.5  # <--"],
        r"start: expected 3 probabilities, got 2",
    ),
    ("start wildcard", [BODY, "start include: *  # <--"], r"wildcard '\*' is not allowed"),
    ("start excludes all", [BODY, "start exclude: 0 1 2  # <--"], r"excludes every state"),
    ("start sum off", [BODY, "start: 0.5 0.5 0.5  # <--"], r"start: the probabilities sum to 1.5"),
]


@pytest.mark.parametrize(
    ("lines", "pattern"), [c[1:] for c in MALFORMED_CASES], ids=[c[0] for c in MALFORMED_CASES]
)
def test_malformed_input_names_the_line(lines: list[str], pattern: str) -> None:
    text = doc(*lines)
    with pytest.raises(ParseError, match=pattern) as info:
        parse_pomdp(text, "bad.pomdp")
    assert info.value.line == marked_line(text)
    assert info.value.field == f"bad.pomdp:{marked_line(text)}"


@pytest.mark.parametrize(
    ("text", "line", "pattern"),
    [
        ("discount: 0.9\ndiscount: 0.8\n", 2, r"discount: declared twice \(first at line 1\)"),
        ("discount: 1.5\n", 1, r"discount: must be in \[0, 1\], got 1.5"),
        ("discount: x\n", 1, r"expected a discount factor, got 'x'"),
        ("values: profit\n", 1, r"expected 'reward' or 'cost', got 'profit'"),
        ("\n\nstates: a b a\n", 3, r"duplicate state name 'a'"),
        ("states: T x\n", 1, r"reserved word 'T' cannot be a state name"),
        ("states: 0\n", 1, r"need at least one state"),
        ("hello\ndiscount: 0.9\n", 1, r"unexpected 'hello' before the first keyword"),
        ("discont: 0.9\n", 1, r"unknown keyword 'discont'"),
        ("discount: 0.9\nstates:\n", 2, r"states: expected a number of states"),
    ],
)
def test_malformed_preamble(text: str, line: int, pattern: str) -> None:
    with pytest.raises(ParseError, match=pattern) as info:
        parse_pomdp(text)
    assert info.value.line == line


@pytest.mark.parametrize(
    ("text", "missing"),
    [
        (BASE.replace("discount: 0.95\n", "") + BODY, "discount"),
        (BASE.replace("actions: a b\n", ""), "actions"),
        ("", "discount"),
    ],
)
def test_missing_declarations(text: str, missing: str) -> None:
    with pytest.raises(ParseError, match=f"missing '{missing}:' declaration") as info:
        parse_pomdp(text)
    assert info.value.line is None


@pytest.mark.parametrize(
    ("body", "pattern"),
    [
        ("O: * uniform", r"T: no transition probabilities given \(no 'T:' entry\)"),
        ("T: * uniform", r"O: no observation probabilities given \(no 'O:' entry\)"),
    ],
)
def test_missing_sections(body: str, pattern: str) -> None:
    with pytest.raises(ParseError, match=pattern) as info:
        parse_pomdp(doc(body))
    assert info.value.line is None


def test_errors_are_parse_errors_and_value_errors() -> None:
    with pytest.raises(ValueError, match="unknown state"):
        parse_pomdp(doc(BODY, "T: a : nowhere : left 1.0"))


WORDS = [
    *("T", "O", "R", ":", "*", "uniform", "identity", "start", "start include", "start exclude"),
    *("discount", "values", "states", "actions", "observations", "reward", "cost", "\n", "#"),
    *("left", "mid", "right", "a", "b", "u", "v", "x", "0", "1", "2", "7", "01", "-1", "0.5"),
    *("1e999", "nan", "-0", "\r"),
]


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(WORDS), max_size=40))
def test_any_token_soup_parses_or_raises_a_parse_error(words: list[str]) -> None:
    try:
        f = parse_pomdp(doc(" ".join(words)))
    except ParseError as exc:
        assert exc.line is None or exc.line >= 1
    else:
        assert f.model.n_states == 3


# --------------------------------------------------------------------------------------------
# writer
# --------------------------------------------------------------------------------------------


def tiny_model(names: bool = True) -> TabularPOMDP:
    t = np.array([[[0.5, 0.5], [0.0, 1.0]]])
    z = np.array([[[1.0, 0.0, 0.0], [0.25, 0.25, 0.5]]])
    r = np.array([[0.1], [-2.0]])
    b0 = np.array([1.0, 0.0])
    if not names:
        return TabularPOMDP(t, r, z, 0.95, b0)
    return TabularPOMDP(t, r, z, 0.95, b0, ("s0", "s1"), ("go",), ("a", "b", "c"))


def test_writer_canonical_text_with_names() -> None:
    assert write_pomdp(tiny_model()) == (
        "discount: 0.95\n"
        "values: reward\n"
        "states: s0 s1\n"
        "actions: go\n"
        "observations: a b c\n"
        "start: 1.0 0.0\n"
        "\n"
        "T: go\n"
        "0.5 0.5\n"
        "0.0 1.0\n"
        "\n"
        "O: go\n"
        "1.0 0.0 0.0\n"
        "0.25 0.25 0.5\n"
        "\n"
        "R: go : s0 : * : * 0.1\n"
        "R: go : s1 : * : * -2.0\n"
    )


def test_writer_uses_counts_and_indices_without_names() -> None:
    text = write_pomdp(tiny_model(names=False))
    assert "states: 2\nactions: 1\nobservations: 3\n" in text
    assert "T: 0\n" in text and "R: 0 : 1 : * : * -2.0\n" in text
    assert_bitwise_equal(tiny_model(names=False), parse_pomdp(text).model)


def random_model(seed: int, n_s: int, n_a: int, n_o: int, names: bool) -> TabularPOMDP:
    rng = np.random.default_rng(seed)
    t = rng.dirichlet(np.full(n_s, 0.3), size=(n_a, n_s))
    z = rng.dirichlet(np.full(n_o, 0.3), size=(n_a, n_s))
    r = rng.normal(size=(n_s, n_a)) * 10.0 ** rng.integers(-300, 300, size=(n_s, n_a))
    r.flat[0] = -0.0
    r.flat[-1] = 1 / 3
    b0 = rng.dirichlet(np.ones(n_s))
    label = (lambda p, n: tuple(f"{p}{i}" for i in range(n))) if names else (lambda p, n: None)
    return TabularPOMDP(
        t, r, z, float(rng.uniform()), b0, label("s", n_s), label("act-", n_a), label("o_", n_o)
    )


@pytest.mark.parametrize(
    ("seed", "n_s", "n_a", "n_o", "names"),
    [(0, 1, 1, 1, True), (1, 1, 2, 3, False), (2, 5, 3, 4, True), (3, 7, 2, 2, False)],
)
def test_random_models_round_trip_bitwise(
    seed: int, n_s: int, n_a: int, n_o: int, names: bool
) -> None:
    m = random_model(seed, n_s, n_a, n_o, names)
    text = write_pomdp(m)
    f = parse_pomdp(text)
    assert f.warnings == ()
    assert_bitwise_equal(m, f.model)
    if m.rewards.size > 1:
        assert np.signbit(f.model.rewards.flat[0])  # -0.0 survives
    assert write_pomdp(f.model) == text


@pytest.mark.parametrize(
    ("names", "pattern"),
    [
        (("a b", "c"), "white space"),
        (("x:y", "c"), "white space, ':' or '#'"),
        (("T", "c"), "reserved word"),
        (("*", "c"), "reserved word"),
    ],
)
def test_writer_refuses_names_it_cannot_write(names: tuple[str, str], pattern: str) -> None:
    m = TabularPOMDP(np.broadcast_to(np.eye(2), (1, 2, 2)), np.zeros((2, 1)), state_names=names)
    with pytest.raises(ValidationError, match=pattern):
        write_pomdp(m)


def test_writer_refuses_a_single_numeric_name() -> None:
    m = TabularPOMDP(np.ones((1, 1, 1)), np.zeros((1, 1)), state_names=("7",))
    with pytest.raises(ValidationError, match="reads as a count"):
        write_pomdp(m)


# --------------------------------------------------------------------------------------------
# reading files
# --------------------------------------------------------------------------------------------


def test_read_pomdp_decodes_utf8_latin1_and_bom(tmp_path: Path) -> None:
    body = doc(BODY).encode()
    for name, raw in [
        ("utf8.pomdp", "# café\n".encode() + body),
        ("latin1.pomdp", "# café\n".encode("latin-1") + body),
        ("bom.pomdp", b"\xef\xbb\xbf" + body),
    ]:
        path = tmp_path / name
        path.write_bytes(raw)
        f = read_pomdp(path)
        assert f.source == str(path)
        np.testing.assert_array_equal(f.model.rewards, 1.0)


def test_read_pomdp_reports_the_file_name_and_line(tmp_path: Path) -> None:
    path = tmp_path / "broken.pomdp"
    text = doc(BODY, "T: a : nowhere : left 1.0  # <--")
    path.write_text(text)
    with pytest.raises(ParseError) as info:
        read_pomdp(path)
    assert info.value.field == f"{path}:{marked_line(text)}"


def test_read_pomdp_missing_file_is_a_parse_error(tmp_path: Path) -> None:
    with pytest.raises(ParseError, match="cannot read the file"):
        read_pomdp(tmp_path / "absent.pomdp")
