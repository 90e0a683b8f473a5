"""Argument types shared by the CLI's verbs: each parses one string or raises
:class:`argparse.ArgumentTypeError` with a one-line message (argparse adds the option name)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

#: Longest argument quoted whole in a message.
QUOTE_CHARS = 40


def shown(text: str) -> str:
    """``repr(text)``, cut to :data:`QUOTE_CHARS` characters (the message stays one short line)."""
    if len(text) <= QUOTE_CHARS:
        return repr(text)
    return f"{text[:QUOTE_CHARS]!r}... ({len(text)} characters)"


def _integer(text: str, rule: str) -> int:
    """``int(text)``, with Python's 4,300-digit limit and the error as one short line."""
    body = text.strip()
    sign, digits = (body[0], body[1:]) if body[:1] in ("+", "-") else ("", body)
    if digits.isascii() and digits.isdigit():
        significant = digits.lstrip("0") or "0"
        if len(significant) > 4000:
            raise argparse.ArgumentTypeError(
                f"must be {rule}, got a {len(significant)}-digit number"
            )
        value = int(significant)
        return -value if sign == "-" else value
    try:
        return int(text)  # e.g. "1_000"
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {rule}, got {shown(text)}") from None


def int_at_least(lo: int) -> Callable[[str], int]:
    """An integer ``>= lo``."""

    def parse(text: str) -> int:
        value = _integer(text, f"an integer >= {lo}")
        if value < lo:
            raise argparse.ArgumentTypeError(f"must be an integer >= {lo}, got {value}")
        return value

    return parse


def int_in(lo: int, hi: int, hi_text: str | None = None) -> Callable[[str], int]:
    """An integer in ``lo..hi`` (``hi_text``: how to write ``hi`` in messages)."""
    rule = f"an integer in {lo}..{hi_text or hi}"

    def parse(text: str) -> int:
        value = _integer(text, rule)
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be {rule}, got {shown(str(value))}")
        return value

    return parse


def float_in(lo: float, hi: float, lo_open: bool = False) -> Callable[[str], float]:
    """A finite number in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number, got {shown(text)}") from None
        ok = math.isfinite(value) and (value > lo if lo_open else value >= lo) and value <= hi
        if not ok:
            lo_s = f"({lo}" if lo_open else f"[{lo}"
            got = text if len(text) <= QUOTE_CHARS else shown(text)
            raise argparse.ArgumentTypeError(f"must be in {lo_s}, {hi}], got {got}")
        return value

    return parse


def param(text: str) -> tuple[str, float]:
    """``KEY=VALUE`` with a numeric value; dashes in the key become underscores."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"must be KEY=VALUE, got {shown(text)}")
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{key.strip()}: must be a number, got {shown(value)}"
        ) from None
    return key.strip().replace("-", "_"), number


_UNITS = {"": 1, "k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}


def byte_size(text: str) -> int:
    """A size in bytes: an integer, optionally with a binary unit (``512M``, ``8G``, ``8GiB``)."""
    t = text.strip().lower().removesuffix("ib").removesuffix("b")
    unit = t[-1:] if t[-1:] in _UNITS and not t[-1:].isdigit() else ""
    number = t[: len(t) - len(unit)]
    try:
        value = float(number) * _UNITS[unit]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be a size in bytes such as 4096, 512M or 8G, got {text!r}"
        ) from None
    if not (math.isfinite(value) and value >= 1):
        raise argparse.ArgumentTypeError(f"must be a positive size, got {text!r}")
    return int(value)
