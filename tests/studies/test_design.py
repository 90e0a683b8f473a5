"""Counterbalancing: balanced Latin squares and seeded block randomisation."""

from __future__ import annotations

import itertools
from collections import Counter

import pytest

from apomdp.errors import ValidationError
from apomdp.studies.design import balanced_latin_square, block_assignment, latin_assignment


@pytest.mark.parametrize("k", [2, 3, 4, 5, 6])
def test_every_condition_is_in_every_position_and_follows_every_other_equally_often(k):
    rows = balanced_latin_square(k)
    assert len(rows) == (k if k % 2 == 0 else 2 * k)
    for row in rows:
        assert sorted(row) == list(range(k))
    n = len(rows)
    for position in range(k):
        assert Counter(row[position] for row in rows) == {c: n // k for c in range(k)}
    pairs = Counter((row[j], row[j + 1]) for row in rows for j in range(k - 1))
    expected = n * (k - 1) // (k * (k - 1))
    assert pairs == {(a, b): expected for a, b in itertools.permutations(range(k), 2)}


def test_the_first_row_is_williams_zigzag():
    assert balanced_latin_square(4) == [[0, 1, 3, 2], [1, 2, 0, 3], [2, 3, 1, 0], [3, 0, 2, 1]]
    assert balanced_latin_square(1) == [[0]]


def test_block_randomisation_balances_every_complete_block_and_is_seeded():
    k, block = 3, 6
    got = [block_assignment(k, block, seed=11, index=i) for i in range(60)]
    for b in range(10):
        assert Counter(got[b * block : (b + 1) * block]) == {0: 2, 1: 2, 2: 2}
    assert got == [block_assignment(k, block, seed=11, index=i) for i in range(60)]
    other = [block_assignment(k, block, seed=12, index=i) for i in range(60)]
    assert other != got
    # a block's draw does not depend on how many participants came before
    assert block_assignment(k, block, 11, 37) == got[37]


def test_latin_orders_are_block_randomised_over_participants():
    k = 3
    orders = [tuple(latin_assignment(k, k, seed=5, index=i)) for i in range(12)]
    square = {tuple(r) for r in balanced_latin_square(k)}
    assert set(orders[:6]) == square and set(orders[6:]) == square  # each block uses each once
    assert orders != [tuple(r) for r in balanced_latin_square(k)] * 2  # shuffled
    assert [tuple(latin_assignment(k, 2, seed=5, index=i)) for i in range(12)] == [
        o[:2] for o in orders
    ]


def test_bad_sizes_are_refused_naming_the_field():
    with pytest.raises(
        ValidationError, match=r"^design\.block_size: must be a positive multiple of 3"
    ):
        block_assignment(3, 4, 0, 0)
    with pytest.raises(ValidationError, match=r"^design\.sessions: must be in 1\.\.3"):
        latin_assignment(3, 4, 0, 0)
