"""Command-line options made from the option table (:mod:`apomdp.config.fields`).

:func:`add_options` adds one ``--flag`` per knob of a surface to a parser, with the knob's
parser, help and default; :func:`options_from_args` reads them back as checked
:class:`~apomdp.config.options.Options` (refusing an option given where it does not apply) and
:func:`condition_from_args` builds the condition. Messages name options by their flags.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from apomdp.config import build, registry
from apomdp.config.fields import Knob, Surface, knobs
from apomdp.config.kinds import Choice, Flag, Params
from apomdp.config.options import Options, check_options, cli_name
from apomdp.errors import ValidationError
from apomdp.experiments.condition import Condition


def _argtype(knob: Knob) -> Callable[[str], Any]:
    flag = knob.cli_flag

    def parse(text: str) -> Any:
        try:
            return knob.kind.parse(text, flag)
        except ValidationError as e:  # argparse names the flag; name anything more precise
            text = e.message if e.field == flag else f"{e.field}: {e.message}"
            raise argparse.ArgumentTypeError(text) from None

    parse.__name__ = knob.name  # argparse names the type in some messages
    return parse


def _default_text(knob: Knob, value: Any) -> str:
    if value is None and knob.unset:
        return f" (default: {knob.unset})"
    if value is None or isinstance(knob.kind, Flag | Params) or value == ():
        return ""
    return f" (default: {value:g})" if isinstance(value, float) else f" (default: {value})"


def add_options(
    parser: argparse.ArgumentParser,
    surface: Surface,
    exclude: Sequence[str] = (),
    defaults: Mapping[str, Any] | None = None,
) -> None:
    """Add the options of every knob of ``surface`` (but ``exclude``) to ``parser``.

    Every option defaults to ``None`` ("not given"); the knob's default is shown in the help
    and filled in by :func:`options_from_args`.
    """
    for knob in knobs(surface):
        if knob.name in exclude:
            continue
        default = (defaults or {}).get(knob.name, knob.default_for(surface))
        help_text = knob.help + _default_text(knob, default)
        if isinstance(knob.kind, Flag):
            const = knob.flag is None  # a renamed switch (--cold-start) turns its knob off
            parser.add_argument(
                knob.cli_flag, dest=knob.name, action="store_const", const=const,
                default=None, help=help_text,
            )  # fmt: skip
            continue
        metavar = knob.metavar
        if metavar is None and isinstance(knob.kind, Choice):
            metavar = "{" + ",".join(knob.kind.allowed()) + "}"
        parser.add_argument(
            knob.cli_flag,
            dest=knob.name,
            type=_argtype(knob),
            action="append" if isinstance(knob.kind, Params) else "store",
            default=None,
            metavar=metavar,
            help=help_text.replace("%", "%%"),
        )


def _params(pairs: Sequence[tuple[str, float]] | None) -> dict[str, float] | None:
    if not pairs:
        return None
    out: dict[str, float] = {}
    for key, value in pairs:
        if key in out and out[key] != value:
            raise ValidationError(key, "given twice with different values")
        out[key] = value
    return out


def options_from_args(
    args: argparse.Namespace,
    surface: Surface,
    exclude: Sequence[str] = (),
    defaults: Mapping[str, Any] | None = None,
) -> Options:
    """The checked options of a parsed command line (see :func:`add_options`).

    Raises
    ------
    ValidationError
        Naming the flag of an option given where it does not apply.
    """
    raw: dict[str, Any] = {}
    for knob in knobs(surface):
        if knob.name in exclude:
            continue
        value = getattr(args, knob.name, None)
        raw[knob.name] = _params(value) if isinstance(knob.kind, Params) else value
    return check_options(raw, surface, cli_name, defaults, exclude)


def renamed(e: ValidationError) -> ValidationError:
    """A library error about a knob, naming its flag instead."""
    return ValidationError(cli_name(e.field), e.message)


def condition_of(options: Options) -> Condition:
    """The condition of checked command-line options (errors name the flags)."""
    try:
        return build.condition(options, registry.scenario(options["scenario"]))
    except ValidationError as e:
        raise renamed(e) from None


def condition_from_args(
    args: argparse.Namespace,
    exclude: Sequence[str] = (),
    overrides: Mapping[str, Any] | None = None,
) -> Condition:
    """The condition of ``simulate``'s options (``overrides`` fix knobs a verb decides)."""
    options = options_from_args(args, Surface.CLI, exclude)
    if overrides:
        options = Options({**options.values, **overrides}, options.given)
    return condition_of(options)
