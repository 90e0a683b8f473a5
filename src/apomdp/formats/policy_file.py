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

import numpy as np

from apomdp.core.policy import AlphaVectorPolicy
from apomdp.errors import ParseError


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


def read_policy(path: str | os.PathLike[str]) -> AlphaVectorPolicy:
    """Read a policy written by :func:`write_policy` (or by APPL)."""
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
        vectors = root.iter("Vector")
        acts, alphas = [], []
        for v in vectors:
            acts.append(int(v.attrib["action"]))
            alphas.append([float(x) for x in (v.text or "").split()])
        if not alphas:
            raise ParseError(str(path), "no <Vector> elements")
        return AlphaVectorPolicy(np.array(alphas), np.array(acts))
    try:
        data = json.loads(text)
        return AlphaVectorPolicy(np.array(data["alphas"], dtype=float), np.array(data["actions"]))
    except (ValueError, KeyError, TypeError) as e:
        raise ParseError(str(path), f"not a policy JSON file: {e}") from None
