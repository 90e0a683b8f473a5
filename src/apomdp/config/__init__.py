"""The configuration layer: names and files (CLI options, TOML specs) become library objects.

This is the one place where strings dispatch to rewards, solvers, users and scenarios: the
option table of every knob (:mod:`~apomdp.config.fields`, :mod:`~apomdp.config.kinds`), its
checks (:mod:`~apomdp.config.options`), the registries of names (:mod:`~apomdp.config.registry`)
and the builders (:mod:`~apomdp.config.build`); experiment specs (:mod:`~apomdp.config.spec`);
a session's configuration and what it resolves to (:mod:`~apomdp.config.session`,
:mod:`~apomdp.config.session_setup`).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.config.fields import Knob, Surface, knobs
    from apomdp.config.options import Options, check_options
    from apomdp.config.session import SessionConfig
    from apomdp.config.session_setup import SessionSetup
    from apomdp.config.spec import (
        ExperimentSpec,
        SpecError,
        load_spec,
        packaged_spec_text,
        paper_spec,
        parse_spec,
    )

#: Where each public name lives (imported on first use).
_NAMES = {
    "ExperimentSpec": "apomdp.config.spec",
    "Knob": "apomdp.config.fields",
    "Options": "apomdp.config.options",
    "SessionConfig": "apomdp.config.session",
    "SessionSetup": "apomdp.config.session_setup",
    "SpecError": "apomdp.config.spec",
    "Surface": "apomdp.config.fields",
    "check_options": "apomdp.config.options",
    "knobs": "apomdp.config.fields",
    "load_spec": "apomdp.config.spec",
    "packaged_spec_text": "apomdp.config.spec",
    "paper_spec": "apomdp.config.spec",
    "parse_spec": "apomdp.config.spec",
}

__all__ = [
    "ExperimentSpec",
    "Knob",
    "Options",
    "SessionConfig",
    "SessionSetup",
    "SpecError",
    "Surface",
    "check_options",
    "knobs",
    "load_spec",
    "packaged_spec_text",
    "paper_spec",
    "parse_spec",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
