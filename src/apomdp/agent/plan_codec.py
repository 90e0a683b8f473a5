"""A plan (a solver's result: policy, warm-start arrays, diagnostics) as bytes, and back.

What a service stores as a session's *last plan* (:mod:`apomdp.service.session_replay`), so a
replica taking the session over, or a restarted service, installs it instead of solving every
plan of the session's life again. The form is NumPy's ``.npz`` (no pickle: loading runs no
code): the arrays as entries, the rest as one JSON entry naming each object's class from
:data:`PLAN_TYPES`. Decoding checks the names against that list, and the classes' own checks
(e.g. :class:`~apomdp.policies.alpha_vectors.AlphaVectorPolicy`'s) run again.
"""

from __future__ import annotations

import dataclasses
import io
import json
import zipfile
from typing import Any

import numpy as np

from apomdp.agent.planning import PlanResult
from apomdp.errors import ValidationError
from apomdp.policies.alpha_vectors import AlphaVectorPolicy
from apomdp.solvers.mdp import MDPSolution
from apomdp.solvers.qmdp import QMDPResult
from apomdp.solvers.sarsop.results import BoundsRecord, SARSOPPlan, SARSOPResult

#: The classes a stored plan may be made of.
PLAN_TYPES: dict[str, type[Any]] = {
    cls.__name__: cls
    for cls in (QMDPResult, SARSOPPlan, SARSOPResult, MDPSolution, AlphaVectorPolicy, BoundsRecord)
}
#: Largest stored plan decoded (bytes, unpacked): a corrupt row cannot exhaust memory.
MAX_PLAN_BYTES = 1 << 30


def encode_plan(result: PlanResult) -> bytes:
    """``result`` as bytes (see the module docstring).

    Raises
    ------
    ValidationError
        Naming ``plan`` if it holds an object of a class not in :data:`PLAN_TYPES`.
    """
    arrays: dict[str, np.ndarray] = {}

    def enc(value: Any) -> Any:
        if isinstance(value, np.ndarray):
            key = f"a{len(arrays)}"
            arrays[key] = value
            return {"array": key}
        if isinstance(value, np.generic):
            return value.item()
        if value is None or isinstance(value, bool | int | float | str):
            return value
        if isinstance(value, tuple | list):
            return {"tuple": [enc(v) for v in value]}
        if dataclasses.is_dataclass(value) and type(value).__name__ in PLAN_TYPES:
            fields = {
                f.name: enc(getattr(value, f.name)) for f in dataclasses.fields(value) if f.init
            }
            return {"type": type(value).__name__, "fields": fields}
        raise ValidationError("plan", f"cannot store an object of type {type(value).__name__}")

    meta = json.dumps(enc(result), allow_nan=True).encode()
    buf = io.BytesIO()
    np.savez(buf, meta=np.frombuffer(meta, dtype=np.uint8), **arrays)  # type: ignore[arg-type]
    return buf.getvalue()


def decode_plan(data: bytes) -> PlanResult:
    """The plan :func:`encode_plan` stored.

    Raises
    ------
    ValidationError
        Naming ``plan`` for bytes that are not a stored plan (a class not allowed, a missing
        array, a malformed entry, one too large).
    """
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            infos = z.zip.infolist()
            if sum(i.file_size for i in infos) > MAX_PLAN_BYTES:
                raise ValidationError("plan", "is larger than a stored plan may be")
            arrays = {k: z[k] for k in z.files}
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as e:
        raise ValidationError("plan", f"is not a stored plan: {e}") from None

    def dec(value: Any) -> Any:
        if isinstance(value, dict):
            if "array" in value:
                key = value["array"]
                if key not in arrays or key == "meta":
                    raise ValidationError("plan", f"misses its array {key!r}")
                return arrays[key]
            if "tuple" in value:
                return tuple(dec(v) for v in value["tuple"])
            cls = PLAN_TYPES.get(str(value.get("type")))
            if cls is None:
                raise ValidationError("plan", f"names an unknown type {value.get('type')!r}")
            return cls(**{str(k): dec(v) for k, v in dict(value["fields"]).items()})
        return value

    try:
        meta = json.loads(bytes(arrays.pop("meta")).decode())
        plan = dec(meta)
    except ValidationError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise ValidationError("plan", f"is not a stored plan: {e}") from None
    if not isinstance(plan, QMDPResult | SARSOPPlan):
        raise ValidationError("plan", "is not a solver's result")
    return plan


__all__ = ["PLAN_TYPES", "decode_plan", "encode_plan"]
