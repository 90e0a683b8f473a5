"""Standard benchmark POMDPs written as ``.pomdp`` text: RockSample and Tag.

Each problem has a function that returns the whole text (:func:`rocksample`, :func:`tag`) and
one that streams it to a file (:func:`write_rocksample`, :func:`write_tag`). Both build the text
from the same generator of chunks (at most one state's entries at a time), so the streaming
writers never hold the file, nor any ``S x S`` structure, in memory: RockSample(11,11), with
247,809 states, is written in constant memory.

The files are sparse lists of ``R``, ``T`` and ``O`` entries, one state at a time, in the
layout of the RockSample files of the public collections (the ZMDP ``RockSample_5_5.pomdp``
is reproduced entry for entry by ``rocksample(5, 5, ROCKSAMPLE_ROCKS[5, 5])``).

RockSample
    Smith & Simmons, "Heuristic Search Value Iteration for POMDPs", UAI 2004: a rover on an
    ``n x n`` grid with ``k`` rocks of unknown value; see :func:`rocksample` for the exact
    rules, names and order.
Tag
    Pineau, Gordon & Thrun, "Point-based value iteration: an anytime algorithm for POMDPs",
    IJCAI 2003: a robot chasing an opponent that moves away from it on a 29-cell map; see
    :func:`tag` and :data:`TAG_CELLS`.
"""

from __future__ import annotations

import contextlib
import math
import numbers
import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from apomdp.errors import ValidationError
from apomdp.formats.files import check_output_file

__all__ = [
    "ROCKSAMPLE_ROCKS",
    "TAG_CELLS",
    "rocksample",
    "tag",
    "write_rocksample",
    "write_tag",
]

Cell = tuple[int, int]

#: Rock positions ``(x, y)`` of the usual RockSample instances, keyed by ``(n, k)``; each starts
#: at the default ``(0, n // 2)``. ``(4, 4)`` and ``(5, 5)`` are the positions stated in the
#: headers of the public ``RockSample_4_4.pomdp`` and ``RockSample_5_5.pomdp`` files (benchmark
#: folder). ``(7, 8)`` and ``(11, 11)`` are the positions of the instances of Smith & Simmons
#: (2004) as recalled from the headers of the ZMDP files; they were not checked against a copy
#: of those files, so treat them as a fixed, documented choice.
ROCKSAMPLE_ROCKS: dict[tuple[int, int], tuple[Cell, ...]] = {
    (4, 4): ((3, 1), (2, 1), (1, 3), (1, 0)),
    (5, 5): ((2, 4), (0, 4), (3, 3), (2, 2), (4, 1)),
    (7, 8): ((2, 0), (0, 1), (3, 1), (6, 3), (2, 4), (3, 4), (5, 5), (1, 6)),
    (11, 11): (
        (0, 3), (0, 7), (1, 8), (2, 4), (3, 3), (3, 8), (4, 3), (5, 8), (6, 1), (9, 3), (9, 9),
    ),
}  # fmt: skip

#: The 29 cells ``(x, y)`` of the Tag map, in the order of their indices: two rows of ten
#: (``y = 0``: cells 0-9, ``y = 1``: cells 10-19) and above columns ``x = 5..7`` three rows of
#: three (``y = 2``: 20-22, ``y = 3``: 23-25, ``y = 4``: 26-28)::
#:
#:     y=4                  26 27 28
#:     y=3                  23 24 25
#:     y=2                  20 21 22
#:     y=1   10 11 12 13 14 15 16 17 18 19
#:     y=0    0  1  2  3  4  5  6  7  8  9
#:       x:   0  1  2  3  4  5  6  7  8  9
TAG_CELLS: tuple[Cell, ...] = (
    *((x, 0) for x in range(10)),
    *((x, 1) for x in range(10)),
    *((x, y) for y in (2, 3, 4) for x in (5, 6, 7)),
)

# The four moves as (dx, dy): north is +y, east +x.
_NORTH, _EAST, _SOUTH, _WEST = (0, 1), (1, 0), (0, -1), (-1, 0)


# --------------------------------------------------------------------------------------------
# Argument checks
# --------------------------------------------------------------------------------------------


def _integer(value: object, field: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValidationError(field, f"must be an integer, got {value!r}")
    if int(value) < low:
        raise ValidationError(field, f"must be at least {low}, got {int(value)}")
    return int(value)


def _real(value: object, field: str, low: float, high: float, *, open_low: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValidationError(field, f"must be a number, got {value!r}")
    x = float(value)
    below = x <= low if open_low else x < low
    if not math.isfinite(x) or below or x > high:
        interval = f"{'(' if open_low else '['}{low:g}, {high:g}]"
        raise ValidationError(field, f"must be in {interval}, got {x!r}")
    return x


def _cell(value: object, n: int, field: str) -> Cell:
    """``value`` as an ``(x, y)`` cell of the ``n x n`` grid."""
    if isinstance(value, str | bytes) or not isinstance(value, Sequence) or len(value) != 2:
        raise ValidationError(field, f"must be a pair (x, y), got {value!r}")
    x, y = (_integer(c, field, 0) for c in value)
    if x >= n or y >= n:
        raise ValidationError(field, f"({x}, {y}) is outside the {n} x {n} grid (0 to {n - 1})")
    return x, y


# --------------------------------------------------------------------------------------------
# Writing chunks
# --------------------------------------------------------------------------------------------


def _write_chunks(path: str | os.PathLike[str], chunks: Iterable[str]) -> Path:
    """Write the chunks to ``path`` one after the other; a failed write removes the file."""
    p = check_output_file(path, "path")
    try:
        with open(p, "w", encoding="utf-8", newline="\n") as f:
            for chunk in chunks:
                f.write(chunk)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            p.unlink()
        if isinstance(exc, OSError):
            raise ValidationError("path", f"cannot write {p}: {exc.strerror or exc}") from None
        raise
    return p


# --------------------------------------------------------------------------------------------
# RockSample
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _RockSample:
    """A checked RockSample instance."""

    n: int
    rocks: tuple[Cell, ...]
    start: Cell
    half_distance: float
    discount: float

    @property
    def k(self) -> int:
        return len(self.rocks)


def _rocksample_instance(
    n: object,
    k: object,
    rocks: object,
    start: object,
    sensor_half_distance: object,
    discount: object,
    seed: int | None,
) -> _RockSample:
    n = _integer(n, "n", 1)
    k = _integer(k, "k", 0)
    if rocks is None:
        if k > n * n:
            raise ValidationError("k", f"{k} rocks do not fit on the {n * n} cells of the grid")
        cells = np.random.default_rng(seed).choice(n * n, size=k, replace=False)
        placed = tuple((int(c) // n, int(c) % n) for c in cells)
    else:
        if isinstance(rocks, str | bytes) or not isinstance(rocks, Sequence):
            raise ValidationError("rocks", f"must be a sequence of (x, y) pairs, got {rocks!r}")
        if len(rocks) != k:
            raise ValidationError("rocks", f"{len(rocks)} positions given for k = {k} rocks")
        placed = tuple(_cell(r, n, f"rocks[{i}]") for i, r in enumerate(rocks))
        seen: dict[Cell, int] = {}
        for i, c in enumerate(placed):
            if c in seen:
                raise ValidationError(f"rocks[{i}]", f"{c} is already the cell of rocks[{seen[c]}]")
            seen[c] = i
    where = (0, n // 2) if start is None else _cell(start, n, "start")
    d0 = (
        float(max(n - 1, 1))
        if sensor_half_distance is None
        else _real(sensor_half_distance, "sensor_half_distance", 0.0, math.inf, open_low=True)
    )
    gamma = _real(discount, "discount", 0.0, 1.0, open_low=False)
    return _RockSample(n, placed, where, d0, gamma)


def _position_label(x: int, y: int, n: int) -> str:
    width = len(str(n - 1))
    return f"s{x:0{width}d}{y:0{width}d}"


def _rocksample_chunks(rs: _RockSample) -> Iterator[str]:
    """The text of the instance, a state's entries at a time."""
    n, k = rs.n, rs.k
    actions = ["amn", "ame", "ams", "amw", *(f"ac{i}" for i in range(k)), "as"]
    a_w = max(len(a) for a in actions)
    act = [a.ljust(a_w) for a in actions]
    bit_strings = [format(b, f"0{k}b") if k else "" for b in range(2**k)]
    s_w = max(10, len(_position_label(0, 0, n)) + k)
    exit_state = "st"
    rock_at = {c: i for i, c in enumerate(rs.rocks)}
    width = len(str(n - 1))
    rock_list = " ".join(f"({x},{y})" for x, y in rs.rocks)

    yield (
        "# state naming convention: s <x> <y> <rock_0> <rock_1> .. <rock_{n-1}>\n"
        + (f"#   (x and y written with {width} digits each)\n" if width > 1 else "")
        + "# action naming convention:\n"
        "#   amn, ame, ams, amw: move in the cardinal directions\n"
        '#   ac0, ac1 .. ac{n-1}: do the "check" action on the indicated rock\n'
        "#   as: sample the rock in the robot's square\n"
        "# observation naming convention:\n"
        '#   ogood, obad: the check sensor is indicating a "good" or "bad" reading\n'
        "#                for the rock.  actions other than check always return ogood.\n"
        f"# initial position is: ({rs.start[0]}, {rs.start[1]})\n"
        f"# rock positions are: {rock_list} \n"
        "\n"
        f"discount: {rs.discount!r}\n"
        "values: reward\n"
        f"actions: {' '.join(actions)}\n"
        "observations: ogood obad\n"
        "\n"
        "states:"
    )
    for x in range(n):
        for y in range(n):
            prefix = _position_label(x, y, n)
            yield "".join(f" {prefix}{bits}" for bits in bit_strings)
    yield f" {exit_state}\n\nstart:"
    p0 = repr(1.0 / 2**k)
    for x in range(n):
        for y in range(n):
            yield (f" {p0}" if (x, y) == rs.start else " 0") * 2**k
    yield f" 0\n\n# E: {exit_state}\n\n"

    def entry(a: int, s: str, reward: float, s2: str) -> str:
        return (
            f"R: {act[a]} : {s.ljust(s_w)} : * : * {reward:f}\n"
            f"T: {act[a]} : {s.ljust(s_w)} : {s2.ljust(s_w)} 1.000000\n"
        )

    good_line = "ogood".ljust(10)
    bad_line = "obad".ljust(10)
    for x in range(n):
        for y in range(n):
            here = _position_label(x, y, n)
            # The moves: (destination prefix or None for the exit, reward).
            moves: list[tuple[str | None, float]] = []
            for dx, dy in (_NORTH, _EAST, _SOUTH, _WEST):
                x2, y2 = x + dx, y + dy
                if 0 <= x2 < n and 0 <= y2 < n:
                    moves.append((_position_label(x2, y2, n), 0.0))
                else:  # leaving the grid: east is the exit, the other sides are forbidden
                    moves.append((None, 10.0 if dx == 1 else -100.0))
            # P(ogood | rock i good) from here; P(ogood | bad) is its complement.
            p_good = []
            for rx, ry in rs.rocks:
                eta = 2.0 ** (-math.hypot(rx - x, ry - y) / rs.half_distance)
                g = f"{(1.0 + eta) / 2.0:f}"
                b = f"{1.0 - float(g):f}"
                p_good.append((g, b))
            sampled = rock_at.get((x, y))
            for bi, bits in enumerate(bit_strings):
                s = here + bits
                s_pad = s.ljust(s_w)
                out = []
                for a, (dest, reward) in enumerate(moves):
                    s2 = exit_state if dest is None else dest + bits
                    out.append(entry(a, s, reward, s2))
                    out.append(f"O: {act[a]} : {s_pad} : {good_line} 1.000000\n\n")
                for i in range(k):
                    a = 4 + i
                    good = (bi >> (k - 1 - i)) & 1
                    g, b = p_good[i] if good else p_good[i][::-1]
                    out.append(entry(a, s, 0.0, s))
                    out.append(f"O: {act[a]} : {s_pad} : {good_line} {g}\n")
                    out.append(f"O: {act[a]} : {s_pad} : {bad_line} {b}\n\n")
                a = 4 + k
                if sampled is None:
                    out.append(entry(a, s, -100.0, exit_state))
                elif bits[sampled] == "1":
                    cleared = bits[:sampled] + "0" + bits[sampled + 1 :]
                    out.append(entry(a, s, 10.0, here + cleared))
                else:
                    out.append(entry(a, s, -10.0, s))
                out.append(f"O: {act[a]} : {s_pad} : {good_line} 1.000000\n\n")
                yield "".join(out)
    yield "".join(
        entry(a, exit_state, 0.0, exit_state)
        + f"O: {act[a]} : {exit_state.ljust(s_w)} : {good_line} 1.000000\n\n"
        for a in range(len(actions))
    )


def rocksample(
    n: int,
    k: int,
    rocks: Sequence[Sequence[int]] | None = None,
    start: Sequence[int] | None = None,
    *,
    sensor_half_distance: float | None = None,
    discount: float = 0.95,
    seed: int | None = 0,
) -> str:
    """RockSample(n, k) (Smith & Simmons 2004) as ``.pomdp`` text.

    A rover on an ``n x n`` grid knows where the ``k`` rocks are but not which are good. It can
    move, check a rock with a sensor whose reading is less reliable the farther the rock is,
    sample the rock of its cell, and leave the grid on the east side.

    States
        ``s<x><y><b_0>...<b_{k-1}>`` for the robot at ``(x, y)`` and rock ``i`` good iff
        ``b_i = 1``, in the order ``x``, then ``y``, then the bits as a binary number (rock 0
        the most significant), followed by the exit state ``st``: ``n * n * 2**k + 1`` states.
        ``x`` and ``y`` are written with as many digits as ``n - 1`` has (so that ``n > 10``
        gives distinct names; one digit, as in the public files, up to ``n = 10``).
    Actions
        ``amn ame ams amw`` (move north ``y + 1``, east ``x + 1``, south, west),
        ``ac0 .. ac{k-1}`` (check rock ``i``), ``as`` (sample).
    Observations
        ``ogood obad``; every action but a check observes ``ogood``.
    Transitions and rewards (immediate, ``R[s, a]``)
        A move inside the grid: 0, the rover moves. Moving east off the grid: +10, to ``st``;
        north, south or west off the grid: -100, to ``st``. A check: 0, nothing changes, and
        ``P(ogood) = (1 + eta) / 2`` if the rock is good, ``(1 - eta) / 2`` if bad, with
        ``eta = 2 ** (-d / d0)``, ``d`` the Euclidean distance from the rover to the rock and
        ``d0`` the ``sensor_half_distance``. Sampling on a good rock: +10, the rock becomes
        bad; on a bad rock: -10, nothing changes; on a cell without a rock: -100, to ``st``.
        ``st`` is absorbing, every action 0 there, observing ``ogood``.
    Start
        The rover at ``start``, each rock good or bad with probability 1/2 independently.

    These are the rules, names, order and number layout (probabilities and rewards with six
    decimals) of the public ``RockSample_5_5.pomdp`` (ZMDP's collection), which
    ``rocksample(5, 5, ROCKSAMPLE_ROCKS[5, 5])`` reproduces exactly.

    Parameters
    ----------
    n
        The side of the grid, at least 1.
    k
        The number of rocks, at least 0.
    rocks
        The ``k`` distinct rock cells ``(x, y)``, ``0 <= x, y < n`` (rock ``i`` is the ``i``-th);
        see :data:`ROCKSAMPLE_ROCKS` for the usual instances. ``None`` draws ``k`` distinct
        cells with ``numpy.random.default_rng(seed)``; the header of the text lists them.
    start
        The rover's initial cell; default ``(0, n // 2)``, the start of the usual instances.
    sensor_half_distance
        ``d0``, the distance at which the sensor's efficiency ``eta`` is 1/2; default
        ``n - 1`` (1 when ``n = 1``). ``d0 = 4`` for ``n = 5`` is what the public
        ``RockSample_5_5.pomdp`` uses; whether its generator used ``n - 1`` or a constant 4
        cannot be told from that one file, so the default is a documented choice for other
        ``n``. ``math.log(2)`` gives ``eta = exp(-d)``, the sensor of the public
        ``RockSample_4_4.pomdp``.
    discount
        ``gamma`` in ``[0, 1]``.
    seed
        Seed of the random rock cells when ``rocks`` is ``None`` (ignored otherwise); ``None``
        for fresh entropy.

    Returns
    -------
    str
        The ``.pomdp`` text. RockSample(7, 8) is 25 MB, RockSample(11, 11) 730 MB:
        write large instances with :func:`write_rocksample` instead.

    Raises
    ------
    ValidationError
        Naming the field: ``n < 1``, ``k < 0``, ``rocks`` not ``k`` pairs, a rock outside the
        grid or on the cell of another (``rocks[i]``), ``start`` outside the grid, more rocks
        than cells, ``sensor_half_distance <= 0`` or ``discount`` outside ``[0, 1]``.

    Examples
    --------
    >>> text = rocksample(1, 0)
    >>> text.split("states:")[1].split()[:2]
    ['s00', 'st']
    """
    rs = _rocksample_instance(n, k, rocks, start, sensor_half_distance, discount, seed)
    return "".join(_rocksample_chunks(rs))


def write_rocksample(
    path: str | os.PathLike[str],
    n: int,
    k: int,
    rocks: Sequence[Sequence[int]] | None = None,
    start: Sequence[int] | None = None,
    *,
    sensor_half_distance: float | None = None,
    discount: float = 0.95,
    seed: int | None = 0,
) -> Path:
    """Write RockSample(n, k) to ``path``, one state's entries at a time (see :func:`rocksample`).

    The memory used does not grow with the number of states. The file is written in place (not
    through a temporary file): a failed write removes it.

    Parameters
    ----------
    path
        The destination file (replaced if it exists).
    n, k, rocks, start, sensor_half_distance, discount, seed
        As for :func:`rocksample`.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValidationError
        For an argument :func:`rocksample` refuses (checked before the file is opened), or if
        the file cannot be written (field ``path``).
    """
    rs = _rocksample_instance(n, k, rocks, start, sensor_half_distance, discount, seed)
    return _write_chunks(path, _rocksample_chunks(rs))


# --------------------------------------------------------------------------------------------
# Tag
# --------------------------------------------------------------------------------------------

_TAG_ACTIONS = ("north", "south", "east", "west", "tag")
_TAG_MOVES = (_NORTH, _SOUTH, _EAST, _WEST)
_TAGGED = len(TAG_CELLS)  # the opponent "index" of the tagged states


def _tag_state(robot: int, opponent: int) -> str:
    return f"r{robot:02d}tagged" if opponent == _TAGGED else f"r{robot:02d}o{opponent:02d}"


def _tag_step(cell: int, move: Cell, index: dict[Cell, int]) -> int:
    """The cell reached by ``move`` from ``cell`` (the same cell if it would leave the map)."""
    x, y = TAG_CELLS[cell]
    return index.get((x + move[0], y + move[1]), cell)


def _opponent_moves(
    robot: int, opponent: int, away: float, index: dict[Cell, int]
) -> dict[int, float]:
    """The opponent's next cell: its distribution given the robot's cell (before the step)."""
    rx, ry = TAG_CELLS[robot]
    ox, oy = TAG_CELLS[opponent]
    half = away / 2.0
    # Half of ``away`` for the move away along x, half for y; along an axis where the two are
    # level, both directions are away (a quarter each).
    options: list[tuple[Cell, float]] = []
    for d, plus, minus in ((ox - rx, _EAST, _WEST), (oy - ry, _NORTH, _SOUTH)):
        if d > 0:
            options.append((plus, half))
        elif d < 0:
            options.append((minus, half))
        else:
            options += [(plus, half / 2.0), (minus, half / 2.0)]
    out = {opponent: 1.0 - away}
    for move, p in options:
        c = _tag_step(opponent, move, index)
        out[c] = out.get(c, 0.0) + p
    return {c: p for c, p in out.items() if p > 0.0}


def _number(p: float) -> str:
    return f"{p:.12g}"


def _tag_chunks(discount: float, away: float) -> Iterator[str]:
    index = {c: i for i, c in enumerate(TAG_CELLS)}
    n_cells = len(TAG_CELLS)
    states = [_tag_state(r, o) for r in range(n_cells) for o in range(n_cells + 1)]
    obs = [*(f"o{c:02d}" for c in range(n_cells)), "seen"]
    a_w = max(len(a) for a in _TAG_ACTIONS)
    s_w = max(len(s) for s in states)
    yield (
        "# Tag (Pineau, Gordon & Thrun 2003), written by apomdp.formats.standard_problems.\n"
        "# map: cells 0-9 at y=0 (x=0..9), 10-19 at y=1, 20-22 / 23-25 / 26-28 at y=2 / 3 / 4\n"
        "#      (x=5..7); north is +y, east +x.\n"
        "# states: r<robot cell>o<opponent cell>, and r<robot cell>tagged once tagged.\n"
        "# observations: o<robot cell> (opponent not in the robot's cell), seen (it is).\n"
        f"# the opponent moves away from the robot with probability {away:g}, else stays.\n"
        "\n"
        f"discount: {discount!r}\n"
        "values: reward\n"
        f"states: {' '.join(states)}\n"
        f"actions: {' '.join(_TAG_ACTIONS)}\n"
        f"observations: {' '.join(obs)}\n"
        f"start exclude: {' '.join(_tag_state(r, _TAGGED) for r in range(n_cells))}\n\n"
    )
    for r in range(n_cells):
        for o in range(n_cells + 1):
            s = _tag_state(r, o).ljust(s_w)
            out = []
            for a, name in enumerate(_TAG_ACTIONS):
                label = name.ljust(a_w)
                if o == _TAGGED:  # absorbing, nothing more to gain or lose
                    reward, nxt = 0.0, {(r, _TAGGED): 1.0}
                elif a == 4 and o == r:
                    reward, nxt = 10.0, {(r, _TAGGED): 1.0}
                else:
                    r2 = r if a == 4 else _tag_step(r, _TAG_MOVES[a], index)
                    reward = -10.0 if a == 4 else -1.0
                    nxt = {(r2, o2): p for o2, p in _opponent_moves(r, o, away, index).items()}
                out.append(f"R: {label} : {s} : * : * {_number(reward)}\n")
                out.extend(
                    f"T: {label} : {s} : {_tag_state(*s2).ljust(s_w)} {_number(p)}\n"
                    for s2, p in sorted(nxt.items())
                )
            seen = obs[-1] if o == r else obs[r]
            out.append(f"O: * : {s} : {seen} 1\n\n")
            yield "".join(out)


def _tag_arguments(discount: float, away_probability: float) -> tuple[float, float]:
    return (
        _real(discount, "discount", 0.0, 1.0, open_low=False),
        _real(away_probability, "away_probability", 0.0, 1.0, open_low=False),
    )


def tag(*, discount: float = 0.95, away_probability: float = 0.8) -> str:
    """Tag (Pineau, Gordon & Thrun 2003) as ``.pomdp`` text: 870 states, 5 actions, 30
    observations.

    A robot and an opponent move on the 29 cells of :data:`TAG_CELLS`; the robot knows its own
    cell but sees the opponent only when they share a cell, and must tag it.

    States
        ``r<R>o<O>`` (robot in cell ``R``, opponent in cell ``O``, two digits each) and
        ``r<R>tagged`` (the opponent tagged, robot in ``R``), in the order robot cell, then
        opponent cell ``0..28`` then ``tagged``: ``29 * 30 = 870`` states.
    Actions
        ``north south east west tag`` (north is ``y + 1``, east ``x + 1``).
    Observations
        ``o00 .. o28``: the robot's cell, the opponent not in it; ``seen``: the opponent is in
        the robot's cell. In a tagged state the observation is the robot's cell. Observations
        depend on the state reached only (the same for every action).
    Transitions and rewards (immediate, ``R[s, a]``)
        A move: -1; the robot moves to the neighbouring cell, or stays if there is none (a
        wall). ``tag`` in the opponent's cell: +10, to ``r<R>tagged``; elsewhere: -10, the
        robot stays. Unless tagged, the opponent moves at the same time, away from the
        robot's cell at the start of the step: with probability ``away_probability / 2`` one
        step along ``x`` away from the robot and ``away_probability / 2`` one step along
        ``y`` away from it (when level with the robot along an axis, each direction of that
        axis has ``away_probability / 4``), staying put with ``1 - away_probability``; a
        step into a wall leaves it where it is. The tagged states are absorbing, every
        action 0 there.
    Start
        Uniform over the 841 untagged states (``start exclude:`` the tagged ones).

    The published problem gives the map, the sizes, the rewards and "moves away with
    probability 0.8"; the axis split of that probability, the simultaneous moves and the
    observation of the tagged states are the rules of the usual implementations, written
    here from that description.

    Parameters
    ----------
    discount
        ``gamma`` in ``[0, 1]``.
    away_probability
        The opponent's probability of moving away, in ``[0, 1]`` (0.8 in the paper).

    Returns
    -------
    str
        The ``.pomdp`` text (about 1 MB).

    Raises
    ------
    ValidationError
        If ``discount`` or ``away_probability`` is outside ``[0, 1]`` (naming it).
    """
    return "".join(_tag_chunks(*_tag_arguments(discount, away_probability)))


def write_tag(
    path: str | os.PathLike[str], *, discount: float = 0.95, away_probability: float = 0.8
) -> Path:
    """Write Tag to ``path``, one state's entries at a time (see :func:`tag`).

    Parameters
    ----------
    path
        The destination file (replaced if it exists; written in place, removed if the write
        fails).
    discount, away_probability
        As for :func:`tag`.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValidationError
        For an argument :func:`tag` refuses, or if the file cannot be written (field ``path``).
    """
    return _write_chunks(path, _tag_chunks(*_tag_arguments(discount, away_probability)))
