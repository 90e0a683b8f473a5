"""The syntax of Cassandra's ``.pomdp`` format: entries, fields, tokens and numbers.

Internal to :mod:`apomdp.formats.pomdp_file` (the reader proper is
:mod:`apomdp.formats.pomdp_reader`). A text is cleaned (:func:`clean`), cut into
``keyword: body`` entries (:func:`split_entries`), and an entry's body into its ``:`` fields and
its data tokens (:func:`split_fields`); the data become numbers with :func:`scalar`,
:func:`numbers` and :func:`block`. Every error is a :class:`~apomdp.errors.ParseError` naming the
source and the line, and quotes at most :data:`QUOTE_CHARS` characters of a token.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ParseError

FloatArray = NDArray[np.float64]

DECLARATIONS = ("discount", "values", "states", "actions", "observations")
RESERVED = frozenset(
    {*DECLARATIONS, "start", "T", "O", "R", "include", "exclude", "uniform", "identity"}
    | {"reward", "cost", "*"}
)
ENTRY_RE = re.compile(
    r"(\s(?=[TORdvsao])([TOR]|discount|values|states|actions|observations"
    r"|start(?:\s+(?:include|exclude))?)\s*:)"
)
COMMENT_RE = re.compile(r"#[^\n]*")
TOKEN_RE = re.compile(r"\S+")
ALL = slice(None)
COLONS = [[":"] * n for n in range(4)]
#: Longest token quoted whole in a message (longer ones are cut, with their length given).
QUOTE_CHARS = 40


def quote(tok: str) -> str:
    """``repr(tok)``, cut to :data:`QUOTE_CHARS` characters (a message stays one short line)."""
    if len(tok) <= QUOTE_CHARS:
        return repr(tok)
    return f"{tok[:QUOTE_CHARS]!r}... ({len(tok)} characters)"


def shorten(name: str) -> str:
    """``name`` itself, or cut to :data:`QUOTE_CHARS` characters and ``...``."""
    return name if len(name) <= QUOTE_CHARS else name[:QUOTE_CHARS] + "..."


# --------------------------------------------------------------------------------------------
# Splitting the text into entries
# --------------------------------------------------------------------------------------------


@dataclass(slots=True)
class Entry:
    """One ``keyword: body`` entry; ``line`` is the keyword's line, ``body_line`` the colon's."""

    keyword: str
    body: str
    line: int
    body_line: int
    source: str

    def line_at(self, pos: int) -> int:
        """The line of character ``pos`` of the body."""
        return self.body_line + self.body.count("\n", 0, pos)

    def error(self, message: str, pos: int | None = None) -> ParseError:
        """A :class:`ParseError` at the entry's line, or at body position ``pos``."""
        line = self.line if pos is None else self.line_at(pos)
        return ParseError(self.source, f"{self.keyword}: {message}", line)

    def field_pos(self, k: int) -> int:
        """Body position of field ``k`` of a well-formed ``f0 : f1 : ... data`` body."""
        parts = self.body.split(":")
        pos = sum(len(p) + 1 for p in parts[:k])
        m = TOKEN_RE.search(parts[k])
        return pos + (m.start() if m is not None else 0)

    def data_pos(self, n_fields: int) -> int:
        """Body position where the data after ``n_fields`` fields starts."""
        if n_fields == 0:
            return 0
        parts = self.body.split(":")
        pos = sum(len(p) + 1 for p in parts[: n_fields - 1])
        m = TOKEN_RE.search(parts[n_fields - 1])
        return pos + (m.end() if m is not None else 0)


def clean(text: str) -> str:
    """Drop a byte-order mark, unify line ends and blank out comments (keeping line numbers)."""
    text = text.removeprefix("\ufeff")
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    if "#" in text:
        text = COMMENT_RE.sub("", text)
    return text


def split_entries(text: str, source: str) -> list[Entry]:
    """Cut comment-free ``text`` at every keyword that follows white space and precedes ``:``."""
    pieces = ENTRY_RE.split("\n" + text)  # the separator includes the preceding white space
    head = pieces[0]
    stray = TOKEN_RE.search(head)
    if stray is not None:
        line = head.count("\n", 0, stray.start())
        word = stray.group()
        if word.rstrip(":") and (word.endswith(":") or head[stray.end() :].lstrip()[:1] == ":"):
            message = f"unknown keyword {quote(word.rstrip(':'))}"
        else:
            message = f"unexpected {quote(word)} before the first keyword (e.g. 'discount:')"
        raise ParseError(source, message, line)
    entries: list[Entry] = []
    line = head.count("\n")  # the line the next piece starts on (the added newline is line 0)
    for i in range(1, len(pieces), 3):
        separator, keyword, body = pieces[i], pieces[i + 1], pieces[i + 2]
        first = line + (separator[0] == "\n")
        line += separator.count("\n")
        if keyword.startswith("start") and keyword != "start":
            keyword = " ".join(keyword.split())
        entries.append(Entry(keyword, body, first, line, source))
        line += body.count("\n")
    return entries


def stray_colon(entry: Entry, part: str, colon_pos: int, what: str) -> ParseError:
    """The error for a ``:`` that cannot be a field separator."""
    toks = part.split()
    if len(toks) > 1:
        return entry.error(f"unknown keyword {quote(toks[-1])} (or a misplaced ':')", colon_pos)
    if not toks:
        return entry.error(f"expected {what} before ':'", colon_pos)
    return entry.error(f"too many ':' fields after {quote(toks[0])}", colon_pos)


def plain_body(entry: Entry) -> str:
    """The body of a declaration, which must not contain ``:``."""
    colon = entry.body.find(":")
    if colon >= 0:
        raise stray_colon(entry, entry.body[:colon], colon, "a value")
    return entry.body


def fields_error(entry: Entry, names: Sequence[str]) -> ParseError:
    """Why ``entry``'s body is not ``f0 : f1 : ... <data>`` with at most ``len(names)`` fields."""
    parts = entry.body.split(":")
    pos = 0
    for i, part in enumerate(parts[:-1]):
        if len(part.split()) != 1 or i >= len(names) - 1:
            return stray_colon(entry, part, pos + len(part), names[min(i, len(names) - 1)])
        pos += len(part) + 1
    return entry.error(f"expected {names[len(parts) - 1]}", pos - 1 if pos else None)


def split_fields(entry: Entry, names: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split ``a : s : ... <data>`` into its fields and its data tokens.

    ``names`` are the fields allowed (at most ``len(names)`` of them).
    """
    body = entry.body
    toks = body.replace(":", " : ").split()
    n = body.count(":")
    if n >= len(names) or len(toks) <= 2 * n or toks[1 : 2 * n : 2] != COLONS[n]:
        raise fields_error(entry, names)
    return toks[0 : 2 * n + 1 : 2], toks[2 * n + 1 :]


# --------------------------------------------------------------------------------------------
# Numbers
# --------------------------------------------------------------------------------------------


def bad_number(entry: Entry, n_fields: int, what: str) -> ParseError:
    """The error for the first data token that is not a finite number."""
    start = entry.data_pos(n_fields)
    for m in TOKEN_RE.finditer(entry.body, start):
        try:
            ok = math.isfinite(float(m.group()))
        except ValueError:
            ok = False
        if not ok:
            return entry.error(f"expected {what}, got {quote(m.group())}", m.start())
    return entry.error(f"expected {what}", start)  # pragma: no cover - defensive


def scalar(entry: Entry, toks: list[str], n_fields: int, what: str) -> float:
    """Exactly one finite number."""
    if len(toks) != 1:
        raise entry.error(f"expected one {what}, got {len(toks)} values")
    try:
        value = float(toks[0])
    except ValueError:
        raise bad_number(entry, n_fields, f"a {what}") from None
    if not math.isfinite(value):
        raise bad_number(entry, n_fields, f"a {what}")
    return value


def numbers(entry: Entry, toks: list[str], n_fields: int, what: str) -> FloatArray:
    """The data tokens ``toks`` as finite floats."""
    try:
        arr = np.array(toks, dtype=np.float64)
    except ValueError:
        raise bad_number(entry, n_fields, what) from None
    if not np.all(np.isfinite(arr)):
        raise bad_number(entry, n_fields, what)
    return arr


def block(
    entry: Entry,
    toks: list[str],
    n_fields: int,
    shape: tuple[int, ...],
    specials: dict[str, Callable[[], FloatArray]],
) -> FloatArray:
    """A row or matrix of ``prod(shape)`` numbers, or one of the ``specials`` keywords."""
    if len(toks) == 1 and toks[0] in specials:
        return specials[toks[0]]()
    size = math.prod(shape)
    if len(toks) != size:
        form = " x ".join(str(n) for n in shape)
        alt = "".join(f" or '{k}'" for k in specials)
        raise entry.error(f"expected {size} numbers (a {form} block){alt}, got {len(toks)}")
    return numbers(entry, toks, n_fields, "a number").reshape(shape)


def is_number(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True
