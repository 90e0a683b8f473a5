"""Files in and out: Cassandra's ``.pomdp`` format (read, written, checked against its limits)
and the package's one way of reading user files and writing outputs atomically
(:mod:`~apomdp.formats.files`), TOML with line numbers in its errors
(:mod:`~apomdp.formats.toml_file`), the exclusive file locks of a results folder and a
session database (:mod:`~apomdp.formats.locks`), output folders in which apomdp replaces
or removes only what it wrote (:mod:`~apomdp.formats.owned`), and the standard benchmark problems
(RockSample, Tag) written as ``.pomdp`` text (:mod:`~apomdp.formats.standard_problems`).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.formats.files import (
        check_output_dir,
        check_output_file,
        read_text_file,
        replace_atomically,
        write_bytes_atomic,
        write_text_atomic,
    )
    from apomdp.formats.locks import LockHeld, hold
    from apomdp.formats.owned import OwnedFolder
    from apomdp.formats.pomdp_file import PomdpFile, parse_pomdp, read_pomdp, write_pomdp
    from apomdp.formats.standard_problems import (
        ROCKSAMPLE_ROCKS,
        TAG_CELLS,
        rocksample,
        tag,
        write_rocksample,
        write_tag,
    )
    from apomdp.formats.toml_file import parse_toml

#: Where each public name lives (imported on first use).
_NAMES = {
    "LockHeld": "apomdp.formats.locks",
    "OwnedFolder": "apomdp.formats.owned",
    "check_not_input": "apomdp.formats.files",
    "hold": "apomdp.formats.locks",
    "PomdpFile": "apomdp.formats.pomdp_file",
    "ROCKSAMPLE_ROCKS": "apomdp.formats.standard_problems",
    "TAG_CELLS": "apomdp.formats.standard_problems",
    "check_output_dir": "apomdp.formats.files",
    "check_output_file": "apomdp.formats.files",
    "parse_pomdp": "apomdp.formats.pomdp_file",
    "parse_toml": "apomdp.formats.toml_file",
    "read_pomdp": "apomdp.formats.pomdp_file",
    "read_text_file": "apomdp.formats.files",
    "replace_atomically": "apomdp.formats.files",
    "rocksample": "apomdp.formats.standard_problems",
    "tag": "apomdp.formats.standard_problems",
    "write_bytes_atomic": "apomdp.formats.files",
    "write_pomdp": "apomdp.formats.pomdp_file",
    "write_rocksample": "apomdp.formats.standard_problems",
    "write_tag": "apomdp.formats.standard_problems",
    "write_text_atomic": "apomdp.formats.files",
}

__all__ = [
    "ROCKSAMPLE_ROCKS",
    "TAG_CELLS",
    "LockHeld",
    "OwnedFolder",
    "PomdpFile",
    "check_not_input",
    "check_output_dir",
    "check_output_file",
    "hold",
    "parse_pomdp",
    "parse_toml",
    "read_pomdp",
    "read_text_file",
    "replace_atomically",
    "rocksample",
    "tag",
    "write_bytes_atomic",
    "write_pomdp",
    "write_rocksample",
    "write_tag",
    "write_text_atomic",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
