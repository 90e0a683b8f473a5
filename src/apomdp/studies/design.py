"""Counterbalancing: which condition(s), in which order, the ``n``-th enrolled participant gets.

Two designs, both reproducible from the study's seed and independent of how many participants
are planned (a replacement enrolled past the plan continues the same sequence):

- **between** subjects — seeded *block randomisation*: participants are taken in blocks of
  ``block_size`` (a multiple of the number ``k`` of conditions); each block holds every
  condition ``block_size / k`` times, in an order drawn afresh for the block. After every
  complete block the groups are exactly equal in size, and the next assignment cannot be
  guessed from the previous ones beyond the block.
- **within** subjects — a *balanced Latin square* (Williams 1949): every condition appears in
  every position equally often and, for first-order carry-over, every condition follows every
  other one equally often. For even ``k`` that takes ``k`` orders; for odd ``k`` the ``k`` rows
  and their mirror images, ``2k`` orders. Which participant gets which order is itself
  block-randomised over the orders (each block of ``len(orders)`` participants uses every order
  once), so the balance holds after every complete block. A design with fewer sessions per
  participant than conditions takes the first sessions of each order.

Random draws use ``Generator(PCG64(SeedSequence(seed, spawn_key=(design, block))))``: block
``b``'s draw never depends on another block's.
"""

from __future__ import annotations

import numpy as np

from apomdp.errors import ValidationError

#: The spawn-key prefixes of the two designs' draws (kept apart from every other stream).
_BETWEEN_KEY = 0xB10C
_WITHIN_KEY = 0x5A0A


def balanced_latin_square(k: int) -> list[list[int]]:
    """The orders of a balanced Latin square of ``k`` conditions (0-based indices).

    Row ``r`` is ``(first[j] + r) mod k`` with ``first = 0, 1, k-1, 2, k-2, ...``; for odd ``k``
    the mirrored rows follow (``2k`` rows in all).

    Raises
    ------
    ValidationError
        If ``k < 1``.
    """
    if k < 1:
        raise ValidationError("conditions", f"need at least 1, got {k}")
    first = [0]
    low, high = 1, k - 1
    while len(first) < k:
        first.append(low)
        low += 1
        if len(first) < k:
            first.append(high)
            high -= 1
    rows = [[(c + r) % k for c in first] for r in range(k)]
    if k % 2 and k > 1:
        rows += [row[::-1] for row in rows]
    return rows


def _generator(design_key: int, seed: int, block: int) -> np.random.Generator:
    return np.random.Generator(
        np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(design_key, block)))
    )


def block_assignment(k: int, block_size: int, seed: int, index: int) -> int:
    """The condition (0-based) of the participant enrolled ``index``-th (0-based), between
    subjects: the ``index % block_size``-th entry of block ``index // block_size``'s order.

    Raises
    ------
    ValidationError
        If ``block_size`` is not a positive multiple of ``k``.
    """
    if k < 1 or block_size < 1 or block_size % k:
        raise ValidationError(
            "design.block_size",
            f"must be a positive multiple of {k} (the conditions), got {block_size}",
        )
    block, position = divmod(index, block_size)
    order = _generator(_BETWEEN_KEY, seed, block).permutation(np.arange(block_size) % k)
    return int(order[position])


def latin_assignment(k: int, sessions: int, seed: int, index: int) -> list[int]:
    """The conditions (0-based, in session order) of the participant enrolled ``index``-th,
    within subjects: an order of the balanced Latin square, block-randomised over participants,
    cut to its first ``sessions`` entries.

    Raises
    ------
    ValidationError
        If ``sessions`` is not in ``1..k``.
    """
    if not 1 <= sessions <= k:
        raise ValidationError(
            "design.sessions", f"must be in 1..{k} (the conditions), got {sessions}"
        )
    orders = balanced_latin_square(k)
    block, position = divmod(index, len(orders))
    row = _generator(_WITHIN_KEY, seed, block).permutation(len(orders))[position]
    return orders[int(row)][:sessions]
