"""Writing and reading alpha-vector policies.

Two formats, chosen by the file name: ``*.policy`` is the XML format of APPL (the C++ SARSOP)
so policies can be exchanged with its tools; anything else is JSON
(``{"actions": [...], "alphas": [[...], ...], "states": S}``). Numbers are written with
``repr`` so they read back exactly.
"""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from apomdp.core.policy import AlphaVectorPolicy
from apomdp.errors import ParseError, ValidationError


def policy_to_xml(policy: AlphaVectorPolicy, model_name: str = "") -> str:
    """APPL ``.policy`` XML text of an unbatched policy."""
    k, s = policy.alphas.shape
    lines = [
        '<?xml version="1.0" encoding="ISO-8859-1"?>',
        f'<Policy version="0.1" type="value" model="{model_name}" xmlns="">',
        f'<AlphaVector vectorLength="{s}" numObsValue="1" numVectors="{k}">',
    ]
    for alpha, act in zip(policy.alphas, policy.actions, strict=True):
        values = " ".join(repr(float(v)) for v in alpha)
        lines.append(f'<Vector action="{int(act)}" obsValue="0">{values} </Vector>')
    lines += ["</AlphaVector>", "</Policy>", ""]
    return "\n".join(lines)


def write_policy(policy: AlphaVectorPolicy, path: str | os.PathLike[str]) -> None:
    """Write ``policy`` to ``path`` (``.policy`` XML or JSON)."""
    p = Path(path)
    if p.suffix == ".policy":
        text = policy_to_xml(policy, p.stem)
    else:
        text = json.dumps(
            {
                "states": policy.n_states,
                "actions": [int(a) for a in policy.actions],
                "alphas": [[float(v) for v in row] for row in policy.alphas],
            }
        )
    p.write_text(text, encoding="utf-8")


def _policy(path: str | os.PathLike[str], alphas: Any, actions: Any) -> AlphaVectorPolicy:
    """The policy of parsed ``alphas``/``actions``, or a :class:`ParseError` naming ``path``."""
    if isinstance(alphas, list) and all(isinstance(row, list) for row in alphas):
        for i, row in enumerate(alphas):
            if len(row) != len(alphas[0]):
                raise ParseError(
                    str(path),
                    f"ragged alpha vectors: vector {i} has {len(row)} entries, "
                    f"vector 0 has {len(alphas[0])}",
                )
    try:
        al, ac = np.array(alphas, dtype=float), np.array(actions)
    except (ValueError, TypeError) as e:
        raise ParseError(str(path), f"expected numeric alpha vectors: {e}") from None
    try:
        return AlphaVectorPolicy(al, ac)
    except ValidationError as e:
        raise ParseError(str(path), str(e)) from None
    except (ValueError, TypeError) as e:  # e.g. an action that is not an integer
        raise ParseError(str(path), f"expected integer actions: {e}") from None


def read_policy(path: str | os.PathLike[str]) -> AlphaVectorPolicy:
    """Read a policy written by :func:`write_policy` (or by APPL).

    Raises
    ------
    ParseError
        If the file cannot be read or is not a policy (one line naming the file).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError as e:
        raise ParseError(str(path), f"cannot read: {e}") from None
    if p.suffix == ".policy":
        try:
            root = ET.fromstring(text)
        except ET.ParseError as e:
            raise ParseError(str(path), f"invalid XML: {e}") from None
        if root.tag != "Policy":
            raise ParseError(str(path), f"expected an APPL <Policy> root element, got <{root.tag}>")
        acts: list[int] = []
        alphas: list[list[float]] = []
        for i, v in enumerate(root.iter("Vector")):
            try:
                acts.append(int(v.attrib["action"]))
            except (KeyError, ValueError):
                got = v.attrib.get("action")
                raise ParseError(
                    str(path), f"<Vector> {i}: expected an integer action attribute, got {got!r}"
                ) from None
            try:
                alphas.append([float(x) for x in (v.text or "").split()])
            except ValueError as e:
                raise ParseError(str(path), f"<Vector> {i}: expected numbers: {e}") from None
        if not alphas:
            raise ParseError(str(path), "no <Vector> elements")
        return _policy(path, alphas, acts)
    try:
        data = json.loads(text)
    except ValueError as e:
        raise ParseError(str(path), f"invalid JSON: {e}") from None
    if not isinstance(data, dict) or "alphas" not in data or "actions" not in data:
        raise ParseError(
            str(path), "expected a JSON object with 'actions' and 'alphas' (not a policy file)"
        )
    return _policy(path, data["alphas"], data["actions"])
