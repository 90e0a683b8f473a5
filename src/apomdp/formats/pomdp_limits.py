"""The ``.pomdp`` reader's memory limit: what a read costs, checked before anything is allocated.

Internal to :mod:`apomdp.formats.pomdp_reader`. :func:`read_cost` is what the declared sizes cost
while read, :func:`_text_cost` what the text costs; a file is read through :func:`_read_capped`,
which stops at the limit, so the whole of a read fits in its ``max_bytes``.
"""

from __future__ import annotations

import os

from apomdp.errors import ParseError, ValidationError
from apomdp.formats.files import open_input

#: Default memory limit of one read (the ``max_bytes`` of :func:`parse_pomdp`): 2 GiB. The
#: declarations' arrays and the text's working memory must fit in it (see :func:`read_cost`).
MAX_BYTES = 2 * 1024**3
#: Working memory per character of text (the tokens of an entry; measured at most ~26).
TEXT_BYTES_PER_CHAR = 32

# Peak bytes per entry while reading: T is held by the reader, the model and the model's
# transition operator (3 x 8) plus a boolean mask; Z by the reader and the model (2 x 8) plus
# a mask. Per (action, state): the lines of T and O rows, the base and the expected rewards.
# Per element of a space: its name/index lookup. Per entry of a dense R(a, s, ., .) table:
# the table (8), and once the product and comparison temporaries of the expectation (9).
_T_ENTRY_BYTES = 25
_Z_ENTRY_BYTES = 17
_ROW_BYTES = 32
_ELEMENT_BYTES = 160
_R_ENTRY_BYTES = 8
_R_TEMP_BYTES = 9
#: A count with more digits is refused before it becomes an ``int`` (Python refuses strings of
#: over 4,300 digits; no memory limit allows 10^18 states).
_MAX_COUNT_DIGITS = 18


def read_cost(n_states: int, n_actions: int, n_observations: int) -> int:
    """Bytes a model of these sizes needs while it is read (before any dense reward table).

    The dense ``T`` (``A x S x S`` numbers) and ``Z`` (``A x S x O``) as held at the peak by the
    reader, the model and its transition operator, the per-row bookkeeping and the lookups of
    the names and indices. A reward that depends on the end state or the observation adds an
    ``S x S x O`` table per action, counted when its ``R:`` entry is read.
    """
    s, a, o = n_states, n_actions, n_observations
    return (
        _T_ENTRY_BYTES * a * s * s
        + _Z_ENTRY_BYTES * a * s * o
        + _ROW_BYTES * a * s
        + _ELEMENT_BYTES * (s + a + o)
    )


def _size(n: int) -> str:
    """``n`` bytes for a message: ``2 GiB``, ``13.4 GiB``, ``512 KiB``."""
    for unit, shift in (("TiB", 40), ("GiB", 30), ("MiB", 20), ("KiB", 10)):
        if n >= 1 << shift:
            return f"{n / (1 << shift):.3g} {unit}"
    return f"{n} bytes"


def _check_max_bytes(max_bytes: int) -> None:
    if isinstance(max_bytes, bool) or not isinstance(max_bytes, int) or max_bytes < 1:
        raise ValidationError("max_bytes", f"must be an integer >= 1, got {max_bytes!r}")


def _text_cost(text: str, source: str, max_bytes: int) -> int:
    """The working memory of ``text``, refusing a text of over ``max_bytes / 32`` characters."""
    text_cost = TEXT_BYTES_PER_CHAR * len(text)
    if text_cost > max_bytes:
        raise ParseError(source, _text_too_long(len(text), "characters", max_bytes))
    return text_cost


def _text_too_long(n: int | None, unit: str, max_bytes: int) -> str:
    """The message for a text over ``max_bytes / 32`` characters (``n`` if known)."""
    allowed = max_bytes // TEXT_BYTES_PER_CHAR
    has = f"has {n:,} {unit}" if n is not None else "is longer"
    return (
        f"the text {has}, over the limit of {allowed:,} {unit} ({_size(allowed)}: the reader's "
        f"memory limit of {_size(max_bytes)} at {TEXT_BYTES_PER_CHAR} bytes per character)"
    )


_CHUNK = 1 << 20


def _read_capped(path: str | os.PathLike[str], source: str, max_bytes: int) -> bytes:
    """The file's bytes, refusing past ``max_bytes / 32`` bytes and non-text (NUL) content.

    Reads in chunks, so a device or pipe without end (``/dev/zero``) costs at most the cap.
    """
    cap = max_bytes // TEXT_BYTES_PER_CHAR
    try:
        with open_input(path) as f:
            size = os.fstat(f.fileno()).st_size
            if size > cap:  # a regular file: known up front
                raise ParseError(source, _text_too_long(size, "bytes", max_bytes))
            chunks: list[bytes] = []
            total = 0
            while chunk := f.read(min(_CHUNK, cap + 1 - total)):
                if not chunks and b"\0" in chunk:
                    at = chunk.index(b"\0")
                    raise ParseError(source, f"not a text file (a NUL byte at offset {at})")
                chunks.append(chunk)
                total += len(chunk)
                if total > cap:
                    raise ParseError(source, _text_too_long(None, "bytes", max_bytes))
    except OSError as exc:
        raise ParseError(source, f"cannot read the file: {exc.strerror or exc}") from exc
    return b"".join(chunks)
