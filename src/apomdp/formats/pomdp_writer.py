"""The ``.pomdp`` writer: a model as canonical text that reads back bit for bit.

Internal to :mod:`apomdp.formats.pomdp_file`, which re-exports :func:`write_pomdp`.
"""

from __future__ import annotations

from apomdp.errors import ValidationError
from apomdp.formats.pomdp_syntax import RESERVED, TOKEN_RE
from apomdp.problem.model import TabularPOMDP
from apomdp.problem.sparse_model import SparsePOMDP

__all__ = ["write_pomdp"]


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------


def _labels(names: tuple[str, ...] | None, n: int, kind: str) -> tuple[str, list[str]]:
    """The declaration body and the per-element labels used for one space."""
    if names is None:
        return str(n), [str(i) for i in range(n)]
    for name in names:
        if not name or TOKEN_RE.fullmatch(name) is None or ":" in name or "#" in name:
            raise ValidationError(
                f"{kind}_names", f"{name!r} cannot be written: white space, ':' or '#'"
            )
        if name in RESERVED:
            raise ValidationError(f"{kind}_names", f"{name!r} is a reserved word of the format")
    if n == 1 and names[0].isascii() and names[0].isdigit():
        raise ValidationError(f"{kind}_names", f"a single name {names[0]!r} reads as a count")
    return " ".join(names), list(names)


def _row(values: list[float]) -> str:
    return " ".join(map(repr, values))


def write_pomdp(model: TabularPOMDP | SparsePOMDP) -> str:
    """Write a model as canonical ``.pomdp`` text.

    The text has ``discount``, ``values: reward``, the ``states`` / ``actions`` /
    ``observations`` declarations (names if the model has them, else counts), the ``start``
    vector, one ``T: <a>`` matrix per action (for a sparse model, one ``T: <a> : <s> : <s'>
    <p>`` line per probability that is not zero instead), one ``O: <a>`` matrix per action and one
    ``R: <a> : <s> : * : *`` line per state and action. Numbers use the shortest repr that
    round-trips, so :func:`parse_pomdp` gives back bitwise-identical arrays.

    Parameters
    ----------
    model
        The POMDP.

    Returns
    -------
    str
        The file's text (ending with a newline).

    Raises
    ------
    ValidationError
        If a name cannot be written (white space, ``:``, ``#``, or a reserved word).
    """
    s_decl, s_lab = _labels(model.state_names, model.n_states, "state")
    a_decl, a_lab = _labels(model.action_names, model.n_actions, "action")
    o_decl, _ = _labels(model.observation_names, model.n_observations, "observation")
    out = [
        f"discount: {float(model.discount)!r}",
        "values: reward",
        f"states: {s_decl}",
        f"actions: {a_decl}",
        f"observations: {o_decl}",
        f"start: {_row(model.b0.tolist())}",
        "",
    ]
    if isinstance(model, TabularPOMDP):
        for a, label in enumerate(a_lab):
            out.append(f"T: {label}")
            out.extend(_row(r) for r in model.transitions[a].tolist())
    else:
        ptr, idx, val = model.t_ptr, model.t_idx.tolist(), model.t_val.tolist()
        n_s = model.n_states
        for row in range(n_s * model.n_actions):
            head = f"T: {a_lab[row // n_s]} : {s_lab[row % n_s]} : "
            out.extend(f"{head}{s_lab[idx[j]]} {val[j]!r}" for j in range(ptr[row], ptr[row + 1]))
    out.append("")
    for a, label in enumerate(a_lab):
        out.append(f"O: {label}")
        out.extend(_row(r) for r in model.Z[a].tolist())
    out.append("")
    rewards = model.rewards.tolist()
    for a, label in enumerate(a_lab):
        out.extend(f"R: {label} : {s} : * : * {rewards[i][a]!r}" for i, s in enumerate(s_lab))
    return "\n".join(out) + "\n"
