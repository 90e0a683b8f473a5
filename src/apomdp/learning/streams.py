"""Per-user random streams for a batch of users (exploration strategies that draw)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class StreamState:
    """A saved position of a :class:`BatchRandom` (buffered uniforms and generator states)."""

    buffer: FloatArray
    position: int
    generators: tuple[dict[str, Any], ...]


class BatchRandom:
    """Per-user random streams for a batch: user ``b`` draws only from ``generators[b]``.

    Uniforms are drawn in blocks per user and handed out in order, so user ``b`` sees the same
    sequence whatever the batch size (every user of a batch consumes the same number).

    Parameters
    ----------
    generators
        One :class:`numpy.random.Generator` per user (one for a single user).
    block
        Uniforms drawn per user at a time.
    """

    def __init__(self, generators: Sequence[np.random.Generator], block: int = 256) -> None:
        if len(generators) < 1:
            raise ValidationError("rng", "needs at least one generator")
        self.generators = list(generators)
        self._block = int(block)
        self._buf = np.zeros((len(self.generators), 0))
        self._pos = 0

    @property
    def size(self) -> int:
        """Number of users."""
        return len(self.generators)

    def uniforms(self, k: int) -> FloatArray:
        """The next ``k`` uniforms in ``[0, 1)`` of every user, shape ``(B, k)``."""
        if self._pos + k > self._buf.shape[1]:
            rest = self._buf[:, self._pos :]
            n = max(self._block, k)
            fresh = np.stack([g.random(n) for g in self.generators])
            self._buf = np.concatenate((rest, fresh), axis=1)
            self._pos = 0
        out = self._buf[:, self._pos : self._pos + k]
        self._pos += k
        return np.asarray(out, dtype=np.float64)

    def state(self) -> StreamState:
        """The current position of every stream (see :meth:`set_state`)."""
        return StreamState(
            self._buf, self._pos, tuple(dict(g.bit_generator.state) for g in self.generators)
        )

    def set_state(self, state: StreamState) -> None:
        """Rewind (or advance) every stream to a position saved by :meth:`state`."""
        if len(state.generators) != len(self.generators):
            raise ValidationError("rng", "the saved state is of a different batch")
        self._buf = state.buffer  # replaced, never modified in place
        self._pos = state.position
        for g, saved in zip(self.generators, state.generators, strict=True):
            g.bit_generator.state = saved
