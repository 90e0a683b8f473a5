"""Nested data (parsed JSON or TOML): finding a value by a rule, with the path that names it."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


def find_leaf(data: Any, match: Callable[[Any], bool], path: str = "") -> tuple[str, Any] | None:
    """The first value in ``data`` (depth first, in order) that ``match`` accepts, with its path.

    Parameters
    ----------
    data
        Dicts, lists and tuples nested to any depth, with other values as leaves.
    match
        Which leaves to look for.
    path
        The path of ``data`` itself (``""`` at the top).

    Returns
    -------
    tuple or None
        ``(path, value)``: keys joined by ``.`` and list positions as ``[i]``, e.g.
        ``"grid[0].prior"``; ``None`` if no leaf matches.
    """
    if not isinstance(data, dict | list | tuple):
        return (path, data) if match(data) else None
    items: Any = (
        ((f"{path}.{k}" if path else str(k), v) for k, v in data.items())
        if isinstance(data, dict)
        else ((f"{path}[{i}]", v) for i, v in enumerate(data))
    )
    for sub, value in items:
        found = find_leaf(value, match, sub)
        if found is not None:
            return found
    return None
