"""One line for a refused request: pydantic's and FastAPI's validation errors as ``<field>: <why>``.

A request whose body or query does not validate is answered ``{"detail": "<field>: <message>"}``
with 422 (400 for malformed JSON): the field is named by its path in the body (``observation[2]``,
``reward_params.alpha``), the message says what was expected and what came.
"""

from __future__ import annotations

import json
from typing import Any

from apomdp.http.models import UNION_MESSAGES


def _json_repr(value: Any) -> str:
    try:
        text = json.dumps(value)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _path(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out or "body"


def _message(err: dict[str, Any], raw: bool = False) -> str:
    kind = err.get("type", "")
    given = err.get("input")
    if raw:  # a query parameter: the text as sent
        shown = str(given)
        got = f", got {shown if len(shown) <= 40 else shown[:37] + '...'}"
    else:
        got = f", got {_json_repr(given)}" if "input" in err else ""
    ctx = err.get("ctx") or {}
    if kind == "missing":
        return "required field missing"
    if kind == "extra_forbidden":
        return "unknown field"
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return f"must be an integer{got}"
    if kind in ("float_type", "float_parsing"):
        return f"must be a number{got}"
    if kind == "string_type":
        return f"must be a string{got}"
    if kind == "list_type":
        return f"must be a list{got}"
    if kind in ("bool_type", "bool_parsing"):
        return f"must be true or false{got}"
    if kind == "too_long":
        return f"must have at most {ctx.get('max_length')} items{got}"
    if kind in ("dict_type", "model_type", "model_attributes_type"):
        return f"must be a JSON object{got}"
    if kind == "greater_than_equal":
        return f"must be >= {ctx.get('ge')}{got}"
    if kind == "less_than_equal":
        return f"must be <= {ctx.get('le')}{got}"
    msg = str(err.get("msg", "invalid"))
    return msg[:1].lower() + msg[1:] + got


def describe_validation(errors: list[dict[str, Any]]) -> tuple[int, str]:
    """One line (and a status code) for pydantic/FastAPI request validation errors."""
    if not errors:
        return 422, "body: invalid request"
    # An unknown field is named first: it is usually the misspelling of a missing one.
    errors = sorted(errors, key=lambda e: e.get("type") != "extra_forbidden")
    first = errors[0]
    loc = tuple(first.get("loc", ()))
    if first.get("type") == "json_invalid":
        err = (first.get("ctx") or {}).get("error", "decode error")
        where = f" at position {loc[1]}" if len(loc) > 1 else ""
        return 400, f"body: malformed JSON ({err}{where})"
    if loc[:1] == ("query",) and len(loc) > 1:
        return 422, f"{_path(loc[1:])}: {_message(first, raw=True)}"
    if loc[:1] != ("body",):
        return 422, f"{_path(loc)}: {_message(first)}"
    loc = loc[1:]
    if loc and loc[0] in UNION_MESSAGES and first.get("type") != "missing":
        top = loc[0]
        mine = [e for e in errors if tuple(e.get("loc", ()))[1:2] == (top,)]
        deep = [e for e in mine if len(e.get("loc", ())) > 3]
        if not deep:
            return 422, f"{top}: {UNION_MESSAGES[str(top)]}"
        first = deep[0]
        loc = (top, *tuple(first["loc"])[3:])
    return 422, f"{_path(loc)}: {_message(first)}"
