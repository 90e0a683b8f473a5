"""TOML input (scenario files, experiment specs) read safely: bounded size, depth and numbers.

:func:`parse_toml` is :func:`tomllib.loads` whose every failure is a one-line
:class:`~apomdp.errors.ParseError` naming the source: malformed TOML, arrays or inline tables
nested more than :data:`MAX_TOML_NESTING` levels deep (``tomllib`` would recurse until Python's
stack gives out), integers of more than 4,300 digits (Python's limit on ``int(str)``).
:func:`read_toml_text` reads a file of at most :data:`MAX_TOML_BYTES` bytes.
"""

from __future__ import annotations

import os
import re
import tomllib
from typing import Any

from apomdp.errors import ParseError
from apomdp.formats.files import read_text_file
from apomdp.formats.nested import find_leaf

__all__ = ["MAX_TOML_BYTES", "MAX_TOML_NESTING", "parse_toml", "read_toml_text"]

#: Largest TOML file read (16 MiB; the largest shipped spec is a few KiB).
MAX_TOML_BYTES = 16 * 2**20
#: Deepest nesting of arrays and inline tables (a spec needs 2, ``params = { rmax = { m = 2 } }``).
MAX_TOML_NESTING = 64

# Strings and comments (skipped: brackets in them do not nest) and the brackets themselves.
_SCAN_RE = re.compile(
    r'"""(?:[^\\]|\\.)*?"""|\'\'\'.*?\'\'\'|"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*|[\[\]{}]',
    re.DOTALL,
)
_LONG_DIGITS_RE = re.compile(r"[0-9_]{4301,}")


def _line(text: str, pos: int) -> int:
    return text.count("\n", 0, pos) + 1


def _too_deep(text: str) -> int | None:
    """The line where arrays/inline tables first nest past :data:`MAX_TOML_NESTING`, if any."""
    depth = 0
    for m in _SCAN_RE.finditer(text):
        tok = m.group()
        if tok in ("[", "{"):
            depth += 1
            if depth > MAX_TOML_NESTING:
                return _line(text, m.start())
        elif tok in ("]", "}"):
            depth = max(depth - 1, 0)
    return None


def _outside_int64(value: Any) -> bool:
    """Whether ``value`` is an integer (not a bool) outside TOML's 64-bit range."""
    return isinstance(value, int) and not isinstance(value, bool) and not -(2**63) <= value < 2**63


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """Parse TOML ``text``; ``source`` names it in errors.

    Raises
    ------
    ParseError
        ``"<source>: invalid TOML: ... (at line <n>)"`` for malformed TOML, nesting deeper than
        :data:`MAX_TOML_NESTING`, an integer of more than 4,300 digits, or one outside TOML's
        64-bit range (which ``tomllib`` does not enforce, e.g. for long hexadecimals).
    """
    line = _too_deep(text)
    if line is not None:
        raise ParseError(
            source,
            f"invalid TOML: arrays or inline tables nested more than {MAX_TOML_NESTING} deep "
            f"(at line {line})",
        )
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ParseError(source, f"invalid TOML: {' '.join(str(e).split())}") from None
    except RecursionError:  # pragma: no cover - the nesting check comes first
        raise ParseError(source, "invalid TOML: nested too deeply") from None
    except ValueError:  # int(str) over Python's digit limit
        m = _LONG_DIGITS_RE.search(text)
        where = f" (at line {_line(text, m.start())})" if m is not None else ""
        raise ParseError(
            source, f"invalid TOML: an integer of more than 4300 digits{where}"
        ) from None
    found = find_leaf(data, _outside_int64)
    if found is not None:
        raise ParseError(
            source, f"invalid TOML: {found[0]}: integers must be in -2^63..2^63-1 (TOML's range)"
        )
    return data


def read_toml_text(path: str | os.PathLike[str], field: str) -> str:
    """The UTF-8 text of a TOML file of at most :data:`MAX_TOML_BYTES` bytes.

    Raises
    ------
    ValidationError
        Naming ``field``, if the file is missing, unreadable or larger (or endless, like
        ``/dev/zero``): see :func:`~apomdp.formats.files.read_text_file`.
    """
    return read_text_file(path, field, MAX_TOML_BYTES)
