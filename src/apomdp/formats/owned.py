"""An output folder whose files apomdp wrote: it replaces or removes those, and nothing else.

A report or an export goes into a folder the user names, which may hold the user's own files
(an ``index.html``, a ``figures/`` of their own). :class:`OwnedFolder` keeps a record of what it
wrote, with each file's SHA-256, in ``.apomdp-files.json``: a file that is in the record and
unchanged since may be replaced or removed; any other existing file is refused (one line naming
it, before anything is written) unless ``force`` is given, and a stale file is removed only if
the record says apomdp wrote it and it is unchanged.

A folder written before records existed has none: the files ``adopt`` names (a results folder's
own report files, when its ``manifest.json`` says it is one) count as written by apomdp.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from collections.abc import Iterable
from pathlib import Path

from apomdp.errors import ValidationError
from apomdp.formats.files import check_output_dir, replace_atomically

__all__ = ["RECORD", "OwnedFolder"]

#: The record of what apomdp wrote in a folder (relative path -> SHA-256).
RECORD = ".apomdp-files.json"


def _digest(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


class OwnedFolder:
    """The output folder ``root`` (see the module docstring).

    Parameters
    ----------
    root
        The folder (created on the first write).
    field
        The option named in errors (``"--out"``).
    force
        Replace files that apomdp did not write too (and remove none of them).
    adopt
        Paths (relative to ``root``) to count as written by apomdp when the folder has no record.

    Raises
    ------
    ValidationError
        If ``root`` cannot be a folder to write in.
    """

    def __init__(
        self,
        root: str | os.PathLike[str],
        field: str,
        force: bool = False,
        adopt: Iterable[str] = (),
    ) -> None:
        self.root = check_output_dir(root, field)
        self.field = field
        self.force = force
        self.record: dict[str, str] = self._load()
        if not (self.root / RECORD).exists():
            for rel in adopt:
                digest = _digest(self.root / rel)
                if digest is not None:
                    self.record[rel] = digest

    def _load(self) -> dict[str, str]:
        with contextlib.suppress(OSError, ValueError):
            data = json.loads((self.root / RECORD).read_text(encoding="utf-8"))
            if isinstance(data, dict) and all(
                isinstance(k, str) and isinstance(v, str) for k, v in data.items()
            ):
                return dict(data)
        return {}

    def _rel(self, path: Path) -> str:
        return path.relative_to(self.root).as_posix()

    def ours(self, path: Path) -> bool:
        """Whether ``path`` is a file apomdp wrote here and nobody changed since."""
        recorded = self.record.get(self._rel(path))
        return recorded is not None and recorded == _digest(path)

    def check(self, paths: Iterable[Path]) -> None:
        """Refuse, before anything is written, to replace a file of ``paths`` apomdp did not
        write (unless ``force``).

        Raises
        ------
        ValidationError
            Naming the first such file.
        """
        if self.force:
            return
        for path in paths:
            if path.is_dir():
                raise ValidationError(self.field, f"{path} is a folder; apomdp writes a file there")
            if path.exists() and not self.ours(path):
                raise ValidationError(
                    self.field,
                    f"{path} exists and was not written by apomdp (or was changed since); "
                    "move it away, choose another folder, or pass --force",
                )

    def write(self, path: Path, data: bytes) -> None:
        """Write ``data`` at ``path`` (below ``root``) atomically, and record it.

        Raises
        ------
        ValidationError
            As :meth:`check`, or if the file cannot be written.
        """
        self.check([path])
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            replace_atomically(path, data)
        except OSError as e:
            raise ValidationError(self.field, f"cannot write {path}: {e.strerror or e}") from None
        self.record[self._rel(path)] = hashlib.sha256(data).hexdigest()
        self._save()

    def remove(self, path: Path) -> bool:
        """Remove ``path`` if apomdp wrote it and it is unchanged (else leave it); whether it
        was removed."""
        rel = self._rel(path)
        if not self.ours(path):
            return False
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        self.record.pop(rel, None)
        self._save()
        return True

    def claim(self) -> None:
        """Keep the record now (creating the folder): what was adopted stays apomdp's, and a
        file that appears later without being written here is the user's."""
        if not (self.root / RECORD).exists():
            self._save()

    def _save(self) -> None:
        text = json.dumps(dict(sorted(self.record.items())), indent=1) + "\n"
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            replace_atomically(self.root / RECORD, text.encode("utf-8"))
        except OSError as e:
            raise ValidationError(self.field, f"cannot write {self.root / RECORD}: {e}") from None
