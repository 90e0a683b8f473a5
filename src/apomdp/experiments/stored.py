"""Reading a results folder back: the manifest, each stored condition, its metrics and series.

:func:`load_run` gives a :class:`StoredRun` (the manifest and a :class:`StoredCondition` per
condition); a condition's files are read only when asked for (:meth:`StoredCondition.metrics`,
:meth:`StoredCondition.series`). The layout is :mod:`apomdp.experiments.results`'s, which writes
it. Needs the optional extra ``apomdp[report]`` (pyarrow) to read the Parquet files; importing
this module does not.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError
from apomdp.experiments.grid import DONE
from apomdp.experiments.metrics import METRICS
from apomdp.experiments.results import (
    FORMAT,
    MANIFEST,
    META_DIR,
    STEPS_DIR,
    TRIALS_DIR,
    labelled,
    pyarrow_modules,
)

FloatArray = NDArray[np.float64]


def read_manifest(root: str | os.PathLike[str]) -> dict[str, Any]:
    """The manifest of a results directory.

    Raises
    ------
    ValidationError
        If the directory has no (readable) manifest.
    """
    path = Path(root) / MANIFEST
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValidationError(
            "results", f"{root} has no {MANIFEST}: not a results directory (run 'apomdp run')"
        ) from None
    except (OSError, ValueError) as e:
        raise ValidationError("results", f"cannot read {path}: {e}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValidationError("results", f"{path} is not an {FORMAT} manifest")
    return data


def read_table(path: Path, columns: Sequence[str] | None = None) -> Any:
    """A Parquet file of the folder as a ``pyarrow.Table`` (``columns``: only those).

    Raises
    ------
    ValidationError
        If it is missing or unreadable.
    """
    _, pq = pyarrow_modules()
    try:
        return pq.read_table(path, columns=list(columns) if columns is not None else None)
    except FileNotFoundError:
        raise ValidationError("results", f"missing file {path}") from None
    except OSError as e:
        raise ValidationError("results", f"cannot read {path}: {e}") from None


@dataclass(frozen=True)
class StepSeries:
    """Per-iteration series of one condition, each ``(trials, iterations)``.

    Attributes
    ----------
    rewards
        Model reward at each step.
    entropy
        Mean ``H(T)`` before each sample is integrated.
    ranks
        Rank (0 = most valuable) of the state before each action.
    """

    rewards: FloatArray
    entropy: FloatArray
    ranks: NDArray[np.int64]


@dataclass(frozen=True)
class StoredCondition:
    """One condition of a results directory, as the manifest and its JSON describe it.

    Attributes
    ----------
    root
        The results directory.
    id, label, grid, status, params, scenario
        From the manifest (the label with its population prior, :func:`labelled`).
    meta
        The per-condition JSON (``None`` unless the condition is complete).
    """

    root: Path
    id: str
    label: str
    grid: str
    status: str
    params: dict[str, Any]
    scenario: dict[str, Any]
    meta: dict[str, Any] | None = field(default=None, compare=False)

    @property
    def complete(self) -> bool:
        """True if results are stored."""
        return self.status == DONE and self.meta is not None

    @property
    def wall_seconds(self) -> float | None:
        """Wall time of the run that produced the results."""
        return None if self.meta is None else float(self.meta["wall_seconds"])

    @property
    def waves(self) -> tuple[dict[str, Any], ...]:
        """Each wave's description (``{"wave", "first_trial", "prior"}``), in order.

        Empty without a population prior, for incomplete conditions and for results stored
        before waves were recorded.
        """
        if self.meta is None:
            return ()
        return tuple(dict(w) for w in self.meta.get("waves") or ())

    def trials_path(self) -> Path:
        """Path of the per-trial Parquet file."""
        return self.root / TRIALS_DIR / f"{self.id}.parquet"

    def steps_path(self) -> Path:
        """Path of the per-step Parquet file."""
        return self.root / STEPS_DIR / f"{self.id}.parquet"

    def metrics(self) -> dict[str, FloatArray]:
        """Per-trial metric arrays (trial order), read from ``data/trials``.

        Results stored before a metric existed lack its column; that metric is then absent
        from the mapping (every metric of :data:`~apomdp.experiments.metrics.METRICS` is
        present for results stored by this version).
        """
        table = read_table(self.trials_path())
        order = np.argsort(table.column("trial").to_numpy(), kind="stable")
        names = set(table.column_names)
        return {
            m: np.asarray(table.column(m).to_numpy(), dtype=np.float64)[order]
            for m in METRICS
            if m in names
        }

    def series(self) -> StepSeries:
        """Reward, entropy and rank series, read from ``data/steps``."""
        table = read_table(self.steps_path(), ["trial", "iteration", "reward", "entropy", "rank"])
        n = int(self.params["iterations"])
        trials = int(self.params["trials"])
        if table.num_rows != n * trials:
            raise ValidationError(
                "results",
                f"{self.steps_path()} has {table.num_rows} rows, expected {trials} x {n}",
            )
        trial = table.column("trial").to_numpy().astype(np.int64)
        it = table.column("iteration").to_numpy().astype(np.int64)
        order = np.argsort(trial * n + it, kind="stable")

        def grid(name: str, dtype: Any) -> Any:
            arr = np.asarray(table.column(name).to_numpy(), dtype=dtype)[order]
            return arr.reshape(trials, n)

        return StepSeries(
            grid("reward", np.float64), grid("entropy", np.float64), grid("rank", np.int64)
        )


@dataclass(frozen=True)
class StoredRun:
    """A results directory: its manifest and its conditions (in spec order)."""

    root: Path
    manifest: dict[str, Any]
    conditions: tuple[StoredCondition, ...]

    def __iter__(self) -> Iterator[StoredCondition]:
        return iter(self.conditions)


def load_run(root: str | os.PathLike[str]) -> StoredRun:
    """Read a results directory's manifest and per-condition JSON files (no Parquet yet).

    A condition recorded as done whose JSON is missing gets the status
    ``"missing: <file>"``.
    """
    base = Path(root)
    manifest = read_manifest(base)
    out = []
    for c in manifest.get("conditions", []):
        status = str(c["status"])
        meta: dict[str, Any] | None = None
        if status == DONE:
            mpath = base / META_DIR / f"{c['id']}.json"
            try:
                meta = json.loads(mpath.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                status = f"missing: {mpath.relative_to(base).as_posix()}"
        out.append(
            StoredCondition(
                base,
                str(c["id"]),
                labelled(str(c["label"]), dict(c["params"])),
                str(c.get("grid", "")),
                status,
                dict(c["params"]),
                dict(c.get("scenario", {})),
                meta,
            )
        )
    return StoredRun(base, manifest, tuple(out))
