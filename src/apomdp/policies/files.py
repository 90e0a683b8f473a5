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

from apomdp.errors import ParseError, ValidationError
from apomdp.formats.files import open_input, write_text_atomic
from apomdp.policies.alpha_vectors import AlphaVectorPolicy

#: What an XML attribute value in double quotes must escape to read back as itself (the
#: whitespace too: a parser turns a raw newline or tab into a space).
_ATTRIBUTE_ESCAPES = str.maketrans(
    {
        "&": "&amp;",
        "<": "&lt;",
        ">": "&gt;",
        '"': "&quot;",
        "\n": "&#10;",
        "\r": "&#13;",
        "\t": "&#9;",
    }
)


def policy_to_xml(policy: AlphaVectorPolicy, model_name: str = "") -> str:
    """APPL ``.policy`` XML text of an unbatched policy (``model_name`` is escaped)."""
    k, s = policy.alphas.shape
    name = model_name.translate(_ATTRIBUTE_ESCAPES)
    lines = [
        '<?xml version="1.0" encoding="ISO-8859-1"?>',
        f'<Policy version="0.1" type="value" model="{name}" xmlns="">',
        f'<AlphaVector vectorLength="{s}" numObsValue="1" numVectors="{k}">',
    ]
    for alpha, act in zip(policy.alphas, policy.actions, strict=True):
        values = " ".join(repr(float(v)) for v in alpha)
        lines.append(f'<Vector action="{int(act)}" obsValue="0">{values} </Vector>')
    lines += ["</AlphaVector>", "</Policy>", ""]
    return "\n".join(lines)


def write_policy(policy: AlphaVectorPolicy, path: str | os.PathLike[str]) -> None:
    """Write ``policy`` to ``path`` (``.policy`` XML or JSON), atomically.

    Raises
    ------
    ValidationError
        If ``path`` cannot be written (a folder, a missing folder, a location that refuses
        files; nothing is left behind), or a vector is not finite (JSON has no infinities).
    """
    p = Path(path)
    if p.suffix == ".policy":
        text = policy_to_xml(policy, p.stem)
    else:
        try:
            text = json.dumps(
                {
                    "states": policy.n_states,
                    "actions": [int(a) for a in policy.actions],
                    "alphas": [[float(v) for v in row] for row in policy.alphas],
                },
                allow_nan=False,
            )
        except ValueError:
            raise ValidationError(
                "alphas", "must be finite to be written as JSON (use a .policy file)"
            ) from None
    write_text_atomic(p, text, "policy")


def _policy(
    path: str | os.PathLike[str], alphas: Any, actions: Any, n_states: int | None = None
) -> AlphaVectorPolicy:
    """The policy of parsed ``alphas``/``actions``, or a :class:`ParseError` naming ``path``.

    ``n_states`` is the declared length of every vector, if the file declares one.
    """
    if isinstance(actions, list):
        for i, act in enumerate(actions):
            if isinstance(act, bool) or not isinstance(act, int):
                raise ParseError(str(path), f"actions[{i}]: expected an integer, got {act!r}")
    if isinstance(alphas, list) and all(isinstance(row, list) for row in alphas):
        for i, row in enumerate(alphas):
            if len(row) != len(alphas[0]):
                raise ParseError(
                    str(path),
                    f"ragged alpha vectors: vector {i} has {len(row)} entries, "
                    f"vector 0 has {len(alphas[0])}",
                )
        if n_states is not None and alphas and len(alphas[0]) != n_states:
            raise ParseError(
                str(path),
                f"the vectors have {len(alphas[0])} entries, the file declares {n_states} states",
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


#: Largest policy file :func:`read_policy` reads (bytes).
MAX_POLICY_BYTES = 1 << 30


def read_policy(path: str | os.PathLike[str]) -> AlphaVectorPolicy:
    """Read a policy written by :func:`write_policy` (or by APPL).

    Raises
    ------
    ParseError
        If the file cannot be read, is larger than :data:`MAX_POLICY_BYTES` (or endless, like
        ``/dev/zero``) or is not a policy (one line naming the file).
    """
    p = Path(path)
    try:
        with open_input(p) as f:
            raw = f.read(MAX_POLICY_BYTES + 1)
    except OSError as e:
        raise ParseError(str(path), f"cannot read: {e.strerror or e}") from None
    if len(raw) > MAX_POLICY_BYTES:
        raise ParseError(str(path), f"larger than the {MAX_POLICY_BYTES:,} bytes a policy may have")
    text = raw.decode("utf-8", errors="replace")
    if p.suffix == ".policy":
        try:
            root = ET.fromstring(text)
        except ET.ParseError as e:
            raise ParseError(str(path), f"invalid XML: {e}") from None
        if root.tag != "Policy":
            raise ParseError(str(path), f"expected an APPL <Policy> root element, got <{root.tag}>")
        declared = _declared_sizes(root, str(path))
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
        n_vectors = declared.get("numVectors")
        if n_vectors is not None and n_vectors != len(alphas):
            raise ParseError(
                str(path),
                f"numVectors is {n_vectors}, the file has {len(alphas)} <Vector> elements",
            )
        return _policy(path, alphas, acts, declared.get("vectorLength"))
    try:
        data = json.loads(text)
    except ValueError as e:
        raise ParseError(str(path), f"invalid JSON: {e}") from None
    if not isinstance(data, dict) or "alphas" not in data or "actions" not in data:
        raise ParseError(
            str(path), "expected a JSON object with 'actions' and 'alphas' (not a policy file)"
        )
    n_states = data.get("states")
    if n_states is not None and (isinstance(n_states, bool) or not isinstance(n_states, int)):
        raise ParseError(str(path), f"states: expected an integer, got {n_states!r}")
    return _policy(path, data["alphas"], data["actions"], n_states)


def _declared_sizes(root: ET.Element, source: str) -> dict[str, int]:
    """APPL's ``vectorLength`` and ``numVectors`` attributes of ``<AlphaVector>``, if given."""
    out: dict[str, int] = {}
    av = root.find("AlphaVector")
    if av is None:
        return out
    for key in ("vectorLength", "numVectors"):
        raw = av.attrib.get(key)
        if raw is None:
            continue
        try:
            out[key] = int(raw)
        except ValueError:
            raise ParseError(
                source, f"<AlphaVector> {key}: expected an integer, got {raw!r}"
            ) from None
    return out
