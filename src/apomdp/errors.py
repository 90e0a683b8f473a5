"""Typed errors raised by the library.

Every error carries a one-line, human-readable message that names the offending field and,
where there is one, the allowed range (line breaks in quoted input are shown escaped). The CLI
turns them into ``exit code 2`` plus that line; the server turns them into an HTTP 4xx. The
library itself never prints.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable

# Characters that break a line or a terminal (C0/C1 controls but tab, line/paragraph separators):
# shown escaped, so that a message stays one line whatever the input quoted in it (a TOML key
# may hold a newline).
_UNPRINTABLE = re.compile("[\x00-\x08\x0a-\x1f\x7f-\x9f\u2028\u2029]")


#: Longest message (and field name) an error carries, in characters: a longer one, quoting a
#: huge input, is cut (the start says what is wrong).
MAX_MESSAGE = 1000


def one_line(text: str, limit: int = MAX_MESSAGE) -> str:
    """``text`` with line breaks and other control characters escaped (``\\n``, ``\\x00``),
    at most ``limit`` characters (cut with ``...``)."""
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    if text.isprintable():
        return text
    out = _UNPRINTABLE.sub(lambda m: repr(m.group())[1:-1], text)
    return out if len(out) <= limit else out[: limit - 3] + "..."


def did_you_mean(word: object, candidates: Iterable[str]) -> str:
    """``"did you mean 'isvr'? "`` for the candidate nearest a mistyped ``word``, else ``""``.

    Meant to open the parenthesis of a message that then lists the allowed values:
    ``f"unknown reward 'isvrr' ({did_you_mean(...)}choose from ...)"``.
    """
    if not isinstance(word, str):
        return ""
    near = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return f"did you mean {near[0]!r}? " if near else ""


class ApomdpError(Exception):
    """Base class of every error the library raises on purpose."""


class ValidationError(ApomdpError, ValueError):
    """A value is outside its allowed domain (wrong shape, range, sum, name, ...).

    Parameters
    ----------
    field
        Dotted name of the offending field, e.g. ``"scenario.variables.satisfaction"``.
    message
        What is wrong and what is allowed.
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = one_line(field, 200)
        self.message = one_line(message)
        super().__init__(f"{self.field}: {self.message}" if self.field else self.message)


class ParseError(ValidationError):
    """A textual input (expression, TOML file, model file) could not be parsed.

    Parameters
    ----------
    field
        What was being parsed (file name, option or key).
    message
        What was expected.
    line
        1-based line number, when the input is a file.
    """

    def __init__(self, field: str, message: str, line: int | None = None) -> None:
        self.line = line
        where = f"{field}:{line}" if line is not None else field
        super().__init__(where, message)


class MissingExtraError(ApomdpError, ImportError):
    """An optional dependency is not installed.

    Parameters
    ----------
    module
        The missing module (``"ray"``, ``"pyarrow"``, ``"matplotlib"``).
    extra
        The package extra that installs it (``"ray"``, ``"report"``).
    what
        What needed it, e.g. ``"the ray backend"``.
    """

    def __init__(self, module: str, extra: str, what: str) -> None:
        self.module = module
        self.extra = extra
        super().__init__(
            f"{what} needs {module}, which is not installed: pip install 'apomdp[{extra}]'"
        )
