import math
from pathlib import Path

import numpy as np
import pytest

from apomdp.errors import ValidationError
from apomdp.formats import parse_pomdp, read_pomdp
from apomdp.formats.standard_problems import (
    ROCKSAMPLE_ROCKS,
    rocksample,
    write_rocksample,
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
        write_rocksample(tmp_path / "missing" / "rs.pomdp", 2, 0)
    assert err.value.field == "path"
