"""Experiment results on disk: per-condition Parquet files and a JSON manifest.

Layout of a results directory::

    manifest.json                     spec, seed, versions, machine, every condition + status
    data/steps/<id>.parquet           one row per trial-iteration of condition <id>
    data/trials/<id>.parquet          one row per trial: every metric of METRICS
    data/conditions/<id>.json         what <id> is, file sizes and SHA-256 (written last);
                                      with a population prior, also its users' waves

``<id>`` is :func:`condition_id`, a hash of :func:`~apomdp.experiments.grid.condition_params`,
so the same condition always maps to the same files. Each file is written to a temporary name
and renamed into place, and the per-condition JSON is written after both Parquet files: a
condition is complete exactly when its JSON exists and the files it lists have the recorded
sizes and hashes. An interrupted run therefore leaves only complete conditions behind, and a
rerun skips them.

Step rows (``data/steps``): ``condition_id`` (string), ``trial``, ``iteration`` (0-based,
int32), ``state`` (flat index before the action, int32), ``state_<variable>`` (its 1-based
level, int16, one column per scenario variable), ``action`` (int16), ``next_state`` (int32),
``reward`` (model reward at the time of acting, bonus included), ``true_impact``
(``V_w(s') - V_w(s)``), ``true_value`` (``V_w(s)``), ``entropy`` (mean ``H(T)`` before the
sample is integrated; all float64) and ``rank`` (0 = most valuable state, int32). Rows are
ordered by trial, then iteration. Trial rows (``data/trials``): ``condition_id``, ``trial`` and
one float64 column per metric of :data:`~apomdp.experiments.metrics.METRICS`; all trial files
share one schema, so ``pandas.read_parquet("DIR/data/trials")`` reads every condition at once
(the manifest says which ids belong to the current spec).

A condition run with a population prior (``params["population_prior"]``) also stores, under
``"waves"`` in its JSON, each wave's description (``{"wave", "first_trial", "prior"}``, see
:attr:`~apomdp.experiments.runner.ConditionResult.waves`); results stored before waves existed
have no such key, and read back as having no waves. Stored labels are read back with the
population prior appended when the label does not name it (:func:`labelled`), e.g. ``"...
prior=mixture(wave=50)"``; the paper's conditions have no population prior, and keep their
labels.

Needs the optional extra ``apomdp[report]`` (pyarrow); importing this module does not.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.metadata
import json
import os
import platform
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from filelock import FileLock
from numpy.typing import NDArray

from apomdp.errors import MissingExtraError, ValidationError
from apomdp.experiments.condition import Condition
from apomdp.experiments.grid import (
    EntryStatus,
    GridEntry,
    canonical_json,
    condition_params,
)
from apomdp.experiments.metrics import METRICS
from apomdp.experiments.runner import ConditionResult
from apomdp.formats.files import TEMPORARY_GLOB, replace_atomically
from apomdp.formats.locks import LockHeld, hold

FloatArray = NDArray[np.float64]

#: Version tag of the on-disk layout.
FORMAT = "apomdp-results/1"
MANIFEST = "manifest.json"
STEPS_DIR = "data/steps"
TRIALS_DIR = "data/trials"
META_DIR = "data/conditions"
LOCK = ".lock"


def pyarrow_modules() -> tuple[Any, Any]:
    try:
        import pyarrow as pa  # type: ignore[import-untyped,unused-ignore]
        import pyarrow.parquet as pq  # type: ignore[import-untyped,unused-ignore]
    except ImportError:  # pragma: no cover - exercised only without the extra
        raise MissingExtraError("pyarrow", "report", "storing results as Parquet") from None
    return pa, pq


def condition_id(condition: Condition) -> str:
    """Stable 12-hex-digit id of a condition: SHA-256 of its canonical parameter JSON."""
    return params_id(condition_params(condition))


def params_id(params: Mapping[str, Any]) -> str:
    """The id of a parameter mapping (see :func:`condition_id`)."""
    return hashlib.sha256(canonical_json(dict(params)).encode("utf-8")).hexdigest()[:12]


def population_prior_label(params: Mapping[str, Any]) -> str:
    """``"prior=mixture(wave=50)"`` for a condition with a population prior, else ``""``.

    Parameters
    ----------
    params
        Condition parameters (:func:`~apomdp.experiments.grid.condition_params`); only
        conditions with a population prior carry ``"population_prior"`` (``{"kind", "wave"}``).
    """
    pop = params.get("population_prior")
    if not isinstance(pop, Mapping):
        return ""
    return f"prior={pop.get('kind')}(wave={pop.get('wave')})"


def labelled(label: str, params: Mapping[str, Any]) -> str:
    """``label`` with :func:`population_prior_label` appended, unless it already names the
    prior (a word ``prior=<kind>...``)."""
    extra = population_prior_label(params)
    named = extra.split("(", 1)[0]
    if not extra or any(w.startswith(named) for w in label.split()):
        return label
    return f"{label} {extra}"


def _plain(obj: Any) -> Any:
    """``obj`` with numpy scalars and arrays turned into JSON-ready Python values."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def versions() -> dict[str, str]:
    """apomdp, Python and numpy versions, and those of scipy, numba, pyarrow, matplotlib, ray."""
    from apomdp import __version__

    out = {
        "apomdp": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
    }
    for dist in ("scipy", "numba", "pyarrow", "matplotlib", "ray"):
        with contextlib.suppress(importlib.metadata.PackageNotFoundError):
            out[dist] = importlib.metadata.version(dist)
    return out


def machine() -> dict[str, Any]:
    """Cores, platform string, architecture and processor of this machine."""
    return {
        "cores": os.cpu_count() or 1,
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
    }


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def _write(path: Path, data: bytes) -> None:
    """Write one file of the folder atomically (its sub-folder created if needed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    replace_atomically(path, data)


def _write_json(path: Path, obj: Any) -> None:
    """Atomically write ``obj`` as indented JSON."""
    _write(path, (json.dumps(obj, indent=2) + "\n").encode("utf-8"))


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def scenario_info(condition: Condition) -> dict[str, Any]:
    """Variables (name -> levels), actions and state count of a condition's scenario."""
    sc = condition.scenario
    return {
        "name": sc.name,
        "variables": dict(zip(sc.space.variables, (int(n) for n in sc.space.levels), strict=True)),
        "actions": list(sc.actions.names),
        "n_states": int(sc.n_states),
    }


def steps_table(cid: str, condition: Condition, result: ConditionResult) -> Any:
    """The per-trial-iteration ``pyarrow.Table`` of a result (schema in the module docstring)."""
    pa, _ = pyarrow_modules()
    n_trials, n_iter = result.actions.shape
    rows = n_trials * n_iter
    state = np.ascontiguousarray(result.states[:, :-1]).reshape(-1)
    levels = condition.scenario.space.levels_of(state)
    cols: dict[str, Any] = {
        "condition_id": pa.repeat(pa.scalar(cid, pa.string()), rows),
        "trial": pa.array(np.repeat(np.arange(n_trials, dtype=np.int32), n_iter)),
        "iteration": pa.array(np.tile(np.arange(n_iter, dtype=np.int32), n_trials)),
        "state": pa.array(state.astype(np.int32)),
    }
    for k, var in enumerate(condition.scenario.space.variables):
        cols[f"state_{var}"] = pa.array(levels[:, k].astype(np.int16))
    cols["action"] = pa.array(result.actions.reshape(-1).astype(np.int16))
    cols["next_state"] = pa.array(
        np.ascontiguousarray(result.states[:, 1:]).reshape(-1).astype(np.int32)
    )
    cols["reward"] = pa.array(result.rewards.reshape(-1).astype(np.float64))
    cols["true_impact"] = pa.array(result.impacts.reshape(-1).astype(np.float64))
    cols["true_value"] = pa.array(result.true_values.reshape(-1).astype(np.float64))
    cols["entropy"] = pa.array(result.entropy.reshape(-1).astype(np.float64))
    cols["rank"] = pa.array(result.ranks.reshape(-1).astype(np.int32))
    meta = {b"apomdp.condition_id": cid.encode(), b"apomdp.format": FORMAT.encode()}
    return pa.table(cols).replace_schema_metadata(meta)


def trials_table(cid: str, result: ConditionResult) -> Any:
    """The per-trial ``pyarrow.Table``: ``condition_id``, ``trial`` and every metric."""
    pa, _ = pyarrow_modules()
    n = int(result.actions.shape[0])
    cols: dict[str, Any] = {
        "condition_id": pa.repeat(pa.scalar(cid, pa.string()), n),
        "trial": pa.array(np.arange(n, dtype=np.int32)),
    }
    for m in METRICS:
        cols[m] = pa.array(np.asarray(result.metrics[m], dtype=np.float64))
    return pa.table(cols)


def _parquet_bytes(table: Any) -> bytes:
    pa, pq = pyarrow_modules()
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd")
    return bytes(sink.getvalue().to_pybytes())


class ResultStore:
    """A results directory (see the module docstring), implementing the grid's result sink.

    Parameters
    ----------
    root
        The directory (created if needed).
    run_info
        Extra manifest content: ``spec`` (name, source, text, seed), ``backend``, ``workers``,
        ... (JSON-ready).

    Use as a context manager to hold the directory's lock file for the duration of a run
    (a second run into the same directory then fails with a clear message).
    """

    def __init__(self, root: str | os.PathLike[str], run_info: Mapping[str, Any] | None = None):
        self.root = Path(root)
        self.run_info = dict(run_info or {})
        self._started = _now()
        self._lock: FileLock | None = None

    # ---------------------------------------------------------------- layout
    def steps_path(self, cid: str) -> Path:
        """``data/steps/<id>.parquet``."""
        return self.root / STEPS_DIR / f"{cid}.parquet"

    def trials_path(self, cid: str) -> Path:
        """``data/trials/<id>.parquet``."""
        return self.root / TRIALS_DIR / f"{cid}.parquet"

    def meta_path(self, cid: str) -> Path:
        """``data/conditions/<id>.json``."""
        return self.root / META_DIR / f"{cid}.json"

    # ------------------------------------------------------------------ lock
    def __enter__(self) -> ResultStore:
        self.root.mkdir(parents=True, exist_ok=True)
        try:
            self._lock = hold(self.root / LOCK)
        except LockHeld as e:
            why = f"{self.root} is in use by another run{e.suffix()}"
            raise ValidationError("out", why) from None
        except OSError as e:
            raise ValidationError("out", f"cannot lock {self.root}: {e.strerror or e}") from None
        self._clean_temporaries()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def _clean_temporaries(self) -> None:
        for sub in (STEPS_DIR, TRIALS_DIR, META_DIR, "."):
            d = self.root / sub
            if d.is_dir():
                for p in d.glob(TEMPORARY_GLOB):
                    with contextlib.suppress(OSError):
                        p.unlink()

    # ------------------------------------------------------------ grid sink
    def is_complete(self, entry: GridEntry) -> bool:
        """True if the entry's JSON exists, its parameters match and its files are intact."""
        params = condition_params(entry.condition)
        cid = params_id(params)
        try:
            meta = json.loads(self.meta_path(cid).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return False
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            return False
        if meta.get("params") != json.loads(canonical_json(params)):
            return False
        files = meta.get("files")
        if not isinstance(files, dict):
            return False
        for kind in ("steps", "trials"):
            info = files.get(kind)
            if not isinstance(info, dict):
                return False
            path = self.root / str(info.get("path", ""))
            try:
                if path.stat().st_size != info.get("bytes"):
                    return False
            except OSError:
                return False
            if _file_sha256(path) != info.get("sha256"):
                return False
        return True

    def save(self, entry: GridEntry, result: ConditionResult) -> None:
        """Write the entry's step and trial Parquet files, then its JSON (each atomically)."""
        cond = entry.condition
        params = condition_params(cond)
        cid = params_id(params)
        files: dict[str, Any] = {}
        for kind, table, path in (
            ("steps", steps_table(cid, cond, result), self.steps_path(cid)),
            ("trials", trials_table(cid, result), self.trials_path(cid)),
        ):
            data = _parquet_bytes(table)
            _write(path, data)
            files[kind] = {
                "path": path.relative_to(self.root).as_posix(),
                "rows": int(table.num_rows),
                "bytes": len(data),
                "sha256": _sha256(data),
            }
        meta = {
            "format": FORMAT,
            "id": cid,
            "label": entry.label,
            "grid": entry.grid,
            "params": params,
            "scenario": scenario_info(cond),
            "wall_seconds": float(result.wall_seconds),
            "files": files,
            "run": dict(self.run_info.get("run", {})),
            "versions": versions(),
            "written": _now(),
        }
        if result.waves:
            meta["waves"] = _plain(list(result.waves))
        _write_json(self.meta_path(cid), meta)

    def record(self, statuses: Sequence[EntryStatus], complete: bool) -> None:
        """(Re)write ``manifest.json`` with the status of every entry."""
        conditions = []
        for st in statuses:
            cond = st.entry.condition
            params = condition_params(cond)
            cid = params_id(params)
            conditions.append(
                {
                    "id": cid,
                    "label": st.entry.label,
                    "grid": st.entry.grid,
                    "status": st.status,
                    "params": params,
                    "scenario": scenario_info(cond),
                    "files": {
                        "steps": self.steps_path(cid).relative_to(self.root).as_posix(),
                        "trials": self.trials_path(cid).relative_to(self.root).as_posix(),
                        "meta": self.meta_path(cid).relative_to(self.root).as_posix(),
                    },
                }
            )
        manifest: dict[str, Any] = {"format": FORMAT}
        manifest.update(self.run_info)
        manifest["run"] = {
            **dict(self.run_info.get("run", {})),
            "started": self._started,
            "updated": _now(),
            "complete": bool(complete),
        }
        manifest["versions"] = versions()
        manifest["machine"] = machine()
        manifest["conditions"] = conditions
        _write_json(self.root / MANIFEST, manifest)
