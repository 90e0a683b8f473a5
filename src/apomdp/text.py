"""Text the package stores and shows, checked once where it comes in.

Every string a user gives that ends up in a store, a reply, a figure or a terminal — a
scenario's name and description, variable, label and action names, study texts, an operator's
notes — goes through :func:`check_text`: valid Unicode (no lone surrogate, which no encoder can
write back out), no control character (C0, DEL, C1, line and paragraph separators; a free text
may hold line breaks and tabs), and a bounded length. A bad string is refused with one line
naming the field, before anything is stored. :func:`shown` escapes what is printed to a
terminal, for text that came in before these checks.
"""

from __future__ import annotations

import re

from apomdp.errors import ValidationError

__all__ = ["MAX_NAME", "MAX_TEXT", "check_text", "shown"]

#: Longest name (of a scenario, a variable, an action, ...), in characters.
MAX_NAME = 64
#: Longest free text (a description, an operator's note), in characters.
MAX_TEXT = 2000

#: Control characters: C0 but tab and newline, DEL, C1, the Unicode line and paragraph
#: separators, and the bidirectional overrides and isolates (which reorder what a terminal shows).
_CONTROL = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069]")
_BREAKS = re.compile("[\t\n]")
_SURROGATE = re.compile("[\ud800-\udfff]")


def check_text(
    value: object, field: str, max_chars: int = MAX_NAME, *, multiline: bool = False
) -> str:
    """``value`` if it is a string that may be stored and shown.

    Parameters
    ----------
    value
        What was given.
    field
        Its name in the error.
    max_chars
        Its longest allowed length.
    multiline
        Whether tabs and line breaks are allowed (free text).

    Raises
    ------
    ValidationError
        Naming ``field``: not a string, a lone surrogate, a control character (its position
        and code point), or longer than ``max_chars``.
    """
    if not isinstance(value, str):
        raise ValidationError(field, f"must be a string, got {type(value).__name__}")
    if len(value) > max_chars:
        raise ValidationError(
            field, f"must be at most {max_chars:,} characters, got {len(value):,}"
        )
    bad = _SURROGATE.search(value)
    if bad is not None:
        raise ValidationError(
            field, f"must be valid Unicode; character {bad.start() + 1} is a lone surrogate"
        )
    bad = _CONTROL.search(value) or (None if multiline else _BREAKS.search(value))
    if bad is not None:
        code = f"U+{ord(bad.group()):04X}"
        raise ValidationError(
            field, f"must not hold control characters; character {bad.start() + 1} is {code}"
        )
    return value


_UNSHOWN = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069\ud800-\udfff]")


def shown(text: str) -> str:
    """``text`` safe to print on a terminal: what :func:`check_text` refuses in a name
    (control characters, tabs and line breaks, bidirectional controls, lone surrogates) escaped
    as ``\\x1b``, ``\\n``, ``\\u202e``, ``\\ud800``; the rest as it is."""
    return _UNSHOWN.sub(lambda m: repr(m.group())[1:-1], text)
