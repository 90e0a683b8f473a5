import math
from pathlib import Path

import numpy as np
import pytest

from apomdp.errors import ValidationError
from apomdp.formats import parse_pomdp, read_pomdp
from apomdp.formats.standard_problems import (
    ROCKSAMPLE_ROCKS,
    TAG_CELLS,
    rocksample,
    tag,
    write_rocksample,
    write_tag,
)
from apomdp.problem.model import TabularPOMDP
from tests.paths import BENCHMARKS

needs_benchmarks = pytest.mark.skipif(not BENCHMARKS.is_dir(), reason="benchmark folder missing")


def assert_same_model(got: TabularPOMDP, want: TabularPOMDP) -> None:
    assert got.state_names == want.state_names
    assert got.action_names == want.action_names
    assert got.observation_names == want.observation_names
    assert got.discount == want.discount
    for name in ("transitions", "observations", "rewards", "initial_belief"):
        a, b = getattr(got, name), getattr(want, name)
        assert a.shape == b.shape, name
        assert np.allclose(a, b, rtol=0, atol=1e-6), name


# --------------------------------------------------------------------------------------------
# RockSample: the public files
# --------------------------------------------------------------------------------------------


@needs_benchmarks
def test_rocksample_5_5_is_the_reference_file():
    text = rocksample(5, 5, rocks=[(2, 4), (0, 4), (3, 3), (2, 2), (4, 1)], start=(0, 2))
    assert ROCKSAMPLE_ROCKS[5, 5] == ((2, 4), (0, 4), (3, 3), (2, 2), (4, 1))
    reference = BENCHMARKS / "RockSample_5_5.pomdp"
    assert_same_model(parse_pomdp(text).model, read_pomdp(reference).model)
    # and, as it happens, the same text byte for byte (comments and layout too)
    assert text == reference.read_text(encoding="utf-8")


@needs_benchmarks
def test_rocksample_4_4_is_the_reference_file_with_its_exponential_sensor():
    # RockSample_4_4.pomdp's sensor is eta = exp(-d) = 2 ** (-d / ln 2); it leaves out the
    # zero rewards, which is the same model
    text = rocksample(4, 4, ROCKSAMPLE_ROCKS[4, 4], sensor_half_distance=math.log(2))
    want = read_pomdp(BENCHMARKS / "RockSample_4_4.pomdp").model
    assert_same_model(parse_pomdp(text).model, want)


# --------------------------------------------------------------------------------------------
# RockSample: the rules, by hand
# --------------------------------------------------------------------------------------------


def test_rocksample_4_4_parses_with_its_sizes_start_and_rules():
    f = parse_pomdp(rocksample(4, 4, ROCKSAMPLE_ROCKS[4, 4]))
    m = f.model
    assert f.warnings == ()
    assert (m.n_states, m.n_actions, m.n_observations) == (4 * 4 * 16 + 1, 4 + 4 + 1, 2)
    assert m.action_names == ("amn", "ame", "ams", "amw", "ac0", "ac1", "ac2", "ac3", "as")
    assert m.observation_names == ("ogood", "obad")
    names = m.state_names
    assert names is not None
    assert names[:3] == ("s000000", "s000001", "s000010") and names[-1] == "st"
    s = {name: i for i, name in enumerate(names)}
    a = {name: i for i, name in enumerate(m.action_names)}
    # start: (0, 2) with each of the 16 rock vectors equally likely
    start = [names[i] for i in np.flatnonzero(m.b0)]
    assert len(start) == 16 and all(n.startswith("s02") for n in start)
    assert np.allclose(m.b0[np.flatnonzero(m.b0)], 1 / 16)
    T, R, Z = m.transitions, m.rewards, m.Z
    assert np.allclose(T.sum(axis=2), 1) and np.allclose(Z.sum(axis=2), 1)

    def row(action: str, state: str) -> dict[str, float]:
        return {names[j]: T[a[action], s[state], j] for j in np.flatnonzero(T[a[action], s[state]])}

    # moves inside the grid: free; east off the grid: +10 and out; other sides: -100 and out
    assert row("amn", "s021010") == {"s031010": 1.0} and R[s["s021010"], a["amn"]] == 0
    assert row("ame", "s311111") == {"st": 1.0} and R[s["s311111"], a["ame"]] == 10
    assert row("amw", "s021010") == {"st": 1.0} and R[s["s021010"], a["amw"]] == -100
    assert row("amn", "s130000") == {"st": 1.0} and R[s["s130000"], a["amn"]] == -100
    # rock 1 is at (2, 1): sampling it good gives +10 and makes it bad; bad: -10, no change
    assert row("as", "s210100") == {"s210000": 1.0} and R[s["s210100"], a["as"]] == 10
    assert row("as", "s210000") == {"s210000": 1.0} and R[s["s210000"], a["as"]] == -10
    # sampling where there is no rock: -100 and out
    assert row("as", "s001111") == {"st": 1.0} and R[s["s001111"], a["as"]] == -100
    # the exit state is absorbing and free
    assert np.all(T[:, s["st"], s["st"]] == 1) and np.all(R[s["st"]] == 0)
    # a check changes nothing; on the rock's own cell it is exact
    assert row("ac1", "s210100") == {"s210100": 1.0}
    assert Z[a["ac1"], s["s210100"]].tolist() == [1.0, 0.0]
    assert Z[a["ac1"], s["s210000"]].tolist() == [0.0, 1.0]
    # every other action observes ogood
    assert np.all(Z[a["amn"], :, 0] == 1) and np.all(Z[a["as"], :, 0] == 1)


def test_rocksample_sensor_efficiency_halves_at_the_half_distance():
    # one rock at (3, 4), rover at (0, 0): d = 5; default d0 = n - 1 = 4
    m = parse_pomdp(rocksample(5, 1, [(3, 4)], start=(0, 0))).model
    assert m.state_names is not None
    s = {name: i for i, name in enumerate(m.state_names)}
    eta = 2 ** (-5 / 4)
    assert m.Z[4, s["s001"], 0] == pytest.approx((1 + eta) / 2, abs=1e-6)
    assert m.Z[4, s["s000"], 0] == pytest.approx((1 - eta) / 2, abs=1e-6)
    m = parse_pomdp(rocksample(5, 1, [(3, 4)], sensor_half_distance=5.0)).model
    assert m.Z[4, s["s001"], 0] == pytest.approx(0.75, abs=1e-6)  # d = 5 = d0: eta = 1/2
    assert m.Z[4, s["s001"]].sum() == 1


def test_rocksample_names_keep_apart_beyond_ten_cells_a_side():
    m = parse_pomdp(rocksample(11, 1, [(10, 1)])).model
    assert m.state_names is not None
    assert m.n_states == 11 * 11 * 2 + 1 == len(set(m.state_names))
    assert m.state_names[:2] == ("s00000", "s00001") and "s10011" in m.state_names
    assert m.b0[m.state_names.index("s00050")] == 0.5  # default start (0, n // 2)


def test_rocksample_random_rocks_are_seeded_and_distinct():
    def header_rocks(text: str) -> list[str]:
        line = next(x for x in text.splitlines() if x.startswith("# rock positions are:"))
        return line.split(":")[1].split()

    a = rocksample(3, 9)  # every cell has a rock
    assert sorted(header_rocks(a)) == sorted(f"({x},{y})" for x in range(3) for y in range(3))
    assert rocksample(4, 3, seed=7) == rocksample(4, 3, seed=7)
    texts = {rocksample(4, 3, seed=s) for s in range(5)}
    assert len(texts) > 1
    m = parse_pomdp(rocksample(4, 3, seed=7)).model
    assert m.n_states == 4 * 4 * 8 + 1


def test_rocksample_of_no_rocks_and_of_one_cell():
    m = parse_pomdp(rocksample(1, 0)).model
    assert m.state_names == ("s00", "st") and m.action_names == ("amn", "ame", "ams", "amw", "as")
    assert m.rewards.tolist() == [[-100, 10, -100, -100, -100], [0, 0, 0, 0, 0]]


def test_write_rocksample_streams_the_same_text(tmp_path: Path):
    path = write_rocksample(tmp_path / "rs.pomdp", 3, 2, [(0, 0), (2, 1)], discount=0.9)
    assert path.read_text(encoding="utf-8") == rocksample(3, 2, [(0, 0), (2, 1)], discount=0.9)
    assert parse_pomdp(path.read_text(encoding="utf-8")).model.discount == 0.9


def test_write_rocksample_7_8_without_reading_it(tmp_path: Path):
    path = write_rocksample(tmp_path / "RockSample_7_8.pomdp", 7, 8, ROCKSAMPLE_ROCKS[7, 8])
    n_states = 7 * 7 * 2**8 + 1
    n_actions = 4 + 8 + 1
    counts = {"T": 0, "O": 0, "R": 0}
    states: list[str] = []
    start: list[str] = []
    lines = 0
    with open(path, encoding="utf-8") as f:
        for line in f:
            lines += 1
            head = line[:2]
            if head in ("T:", "O:", "R:"):
                counts[head[0]] += 1
            elif line.startswith("states:"):
                states = line.split()[1:]
            elif line.startswith("start:"):
                start = line.split()[1:]
            elif line.startswith("# initial position is:"):
                assert line.strip() == "# initial position is: (0, 3)"
    assert len(states) == n_states == 12_545 == len(set(states)) and states[-1] == "st"
    assert len(start) == n_states and start.count("0.00390625") == 256
    assert counts["T"] == counts["R"] == n_states * n_actions
    assert counts["O"] == n_states * n_actions + (n_states - 1) * 8
    assert lines == 11 + 5 + 2 + 2 + 2 + 4 * n_states * n_actions + (n_states - 1) * 8
    assert 20e6 < path.stat().st_size < 30e6


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"n": 0, "k": 0}, "n"),
        ({"n": 2.0, "k": 0}, "n"),
        ({"n": True, "k": 0}, "n"),
        ({"n": 3, "k": -1}, "k"),
        ({"n": 2, "k": 5}, "k"),  # more rocks than cells
        ({"n": 3, "k": 2, "rocks": [(0, 0)]}, "rocks"),
        ({"n": 3, "k": 1, "rocks": "ab"}, "rocks"),
        ({"n": 3, "k": 2, "rocks": [(0, 0), (3, 1)]}, "rocks[1]"),
        ({"n": 3, "k": 2, "rocks": [(0, -1), (1, 1)]}, "rocks[0]"),
        ({"n": 3, "k": 2, "rocks": [(0, 0, 0), (1, 1)]}, "rocks[0]"),
        ({"n": 3, "k": 3, "rocks": [(1, 2), (0, 0), (1, 2)]}, "rocks[2]"),
        ({"n": 3, "k": 0, "start": (0, 3)}, "start"),
        ({"n": 3, "k": 0, "start": (-1, 0)}, "start"),
        ({"n": 3, "k": 0, "sensor_half_distance": 0}, "sensor_half_distance"),
        ({"n": 3, "k": 0, "sensor_half_distance": math.inf}, "sensor_half_distance"),
        ({"n": 3, "k": 0, "discount": 1.5}, "discount"),
    ],
)
def test_rocksample_refuses_bad_arguments_naming_the_field(kwargs, field, tmp_path: Path):
    with pytest.raises(ValidationError) as err:
        rocksample(**kwargs)
    assert err.value.field == field
    path = tmp_path / "never.pomdp"
    with pytest.raises(ValidationError) as err:
        write_rocksample(path, **kwargs)
    assert err.value.field == field
    assert not path.exists()  # checked before the file is opened


def test_write_refuses_a_folder(tmp_path: Path):
    with pytest.raises(ValidationError) as err:
        write_rocksample(tmp_path, 2, 0)
    assert err.value.field == "path"
    with pytest.raises(ValidationError) as err:
        write_tag(tmp_path / "missing" / "tag.pomdp")
    assert err.value.field == "path"


# --------------------------------------------------------------------------------------------
# Tag
# --------------------------------------------------------------------------------------------


def cell(x: int, y: int) -> int:
    return TAG_CELLS.index((x, y))


@pytest.fixture(scope="module")
def tag_model() -> TabularPOMDP:
    f = parse_pomdp(tag())
    assert f.warnings == ()
    return f.model


def test_tag_map_has_29_cells():
    assert len(TAG_CELLS) == len(set(TAG_CELLS)) == 29
    assert cell(0, 0) == 0 and cell(9, 0) == 9 and cell(0, 1) == 10 and cell(9, 1) == 19
    assert cell(5, 2) == 20 and cell(7, 2) == 22 and cell(5, 4) == 26 and cell(7, 4) == 28


def test_tag_sizes_names_and_start(tag_model: TabularPOMDP):
    m = tag_model
    assert (m.n_states, m.n_actions, m.n_observations) == (870, 5, 30)
    assert m.discount == 0.95
    assert m.action_names == ("north", "south", "east", "west", "tag")
    assert m.observation_names == (*(f"o{c:02d}" for c in range(29)), "seen")
    assert m.state_names is not None
    assert m.state_names[:3] == ("r00o00", "r00o01", "r00o02")
    assert m.state_names[29] == "r00tagged" and m.state_names[-1] == "r28tagged"
    tagged = np.array(["tagged" in s for s in m.state_names])
    assert np.all(m.b0[tagged] == 0) and np.allclose(m.b0[~tagged], 1 / 841)
    assert np.allclose(m.transitions.sum(axis=2), 1) and np.allclose(m.Z.sum(axis=2), 1)


def tag_row(m: TabularPOMDP, action: str, robot: int, opponent: int) -> dict[str, float]:
    assert m.state_names is not None and m.action_names is not None
    s = m.state_names.index(f"r{robot:02d}o{opponent:02d}")
    row = m.transitions[m.action_names.index(action), s]
    return {m.state_names[j]: round(float(row[j]), 12) for j in np.flatnonzero(row)}


def test_tag_transitions_by_hand(tag_model: TabularPOMDP):
    m = tag_model
    # robot (0,0) goes north to (0,1); the opponent at (5,1) is east and north of the robot:
    # east to (6,1) 0.4, north to (5,2) 0.4, stays 0.2
    assert tag_row(m, "north", 0, cell(5, 1)) == {
        f"r{cell(0, 1):02d}o{cell(5, 1):02d}": 0.2,
        f"r{cell(0, 1):02d}o{cell(6, 1):02d}": 0.4,
        f"r{cell(0, 1):02d}o{cell(5, 2):02d}": 0.4,
    }
    # robot (0,1) bumps the west wall; the opponent in the corner (9,0) cannot move away
    assert tag_row(m, "west", cell(0, 1), cell(9, 0)) == {"r10o09": 1.0}
    # a failed tag: robot stays at (6,0); the opponent at (6,3) is level along x (east and
    # west 0.2 each) and north of it (north 0.4), stays 0.2
    assert tag_row(m, "tag", cell(6, 0), cell(6, 3)) == {
        "r06o23": 0.2,
        "r06o24": 0.2,
        "r06o25": 0.2,
        "r06o27": 0.4,
    }
    # co-located at (2,1), the robot moves east to (3,1); the opponent, level on both axes,
    # goes east 0.2, west 0.2, south 0.2, and north is a wall (stays 0.2 + 0.2)
    assert tag_row(m, "east", 12, 12) == {
        "r13o02": 0.2,
        "r13o11": 0.2,
        "r13o12": 0.4,
        "r13o13": 0.2,
    }
    # a tag in the opponent's cell ends the chase
    assert tag_row(m, "tag", 12, 12) == {"r12tagged": 1.0}


def test_tag_rewards_and_observations(tag_model: TabularPOMDP):
    m = tag_model
    assert m.state_names is not None
    s = {name: i for i, name in enumerate(m.state_names)}
    R = m.rewards
    assert R[s["r12o12"], 4] == 10 and R[s["r12o13"], 4] == -10
    assert np.all(R[s["r12o13"], :4] == -1) and np.all(R[s["r12o12"], :4] == -1)
    assert int((R == 10).sum()) == 29 and int((R == -10).sum()) == 29 * 28
    tagged = [i for name, i in s.items() if name.endswith("tagged")]
    assert np.all(R[tagged] == 0)
    assert all(np.all(m.transitions[:, i, i] == 1) for i in tagged)
    # the robot sees its own cell, or "seen" when the opponent shares it
    assert np.all(m.Z[:, s["r07o07"], 29] == 1)
    assert np.all(m.Z[:, s["r07o03"], 7] == 1)
    assert np.all(m.Z[:, s["r07tagged"], 7] == 1)


def test_tag_opponent_that_never_moves_away(tmp_path: Path):
    path = write_tag(tmp_path / "tag.pomdp", discount=0.9, away_probability=0.0)
    assert path.read_text(encoding="utf-8") == tag(discount=0.9, away_probability=0.0)
    m = parse_pomdp(path.read_text(encoding="utf-8")).model
    assert m.discount == 0.9
    assert tag_row(m, "north", 0, cell(5, 1)) == {"r10o15": 1.0}


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"discount": -0.1}, "discount"),
        ({"away_probability": 1.2}, "away_probability"),
        ({"away_probability": "0.8"}, "away_probability"),
    ],
)
def test_tag_refuses_bad_arguments(kwargs, field):
    with pytest.raises(ValidationError) as err:
        tag(**kwargs)
    assert err.value.field == field
