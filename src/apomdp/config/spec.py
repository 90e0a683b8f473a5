"""Experiment specs: TOML files that declare grids of experimental conditions.

A spec holds one or more ``[[grid]]`` tables. Every key of a grid takes a single value or a
list of values; a grid expands to the cross product of its lists (the last key in the order
below varies fastest). Keys given at the top level are defaults for every grid::

    name = "my-study"                 # optional: spec name (default: the file name)
    description = "..."               # optional
    seed = 0                          # a default for every grid below

    [[grid]]
    name = "reduced"                  # optional: grid name (default: grid<i>)
    scenario = "reduced"              # built-in name or scenario .toml (relative to this file)
    solver = ["qmdp", "sarsop"]       # POMDP solvers
    reward = ["svr", "isvr", "msvr"]  # reward schemes
    replan_every = [1, 20]            # t_c: re-plan period, 0 = never
    value_period = 0                  # t_V(s): redraw random V(s) every that many steps, 0 = never
    observation_accuracy = 1.0        # in (0, 1]: each variable observed correctly with this p
    trials = 1000
    iterations = 100

Every knob of the option table that is offered in specs is a key (:mod:`apomdp.config.fields`
gives each one's range, default and meaning; defaults in brackets): ``users``
[``"deterministic"``] with ``support`` [all states] and ``concentration`` [1.0] for
``"stochastic"`` users, ``"noisy"`` (``noise_share`` [0.3], ``noise_support`` [3]),
``"drifting"`` (``drift`` [0.01]), ``"abrupt"`` (``change_at`` [50]) and ``"population"``
(``types`` [4], ``type_noise`` [0.1], stochastic types with ``support``, drawn from the
``seed``); ``discount`` [0.95],
``prior`` [0.001], ``info_weight`` [the reward's: 0 for SVR, 1 otherwise]; learning:
``forgetting`` [1.0: none] with ``forgetting_mode`` [``"pair"``] or ``"global"``, ``window``
[none] and ``factored`` [false] (parents from the scenario file's ``[parents]`` table, else
each variable its own); solvers: ``warm_start`` [true], for QMDP ``mdp_solver`` [``"auto"``]
and, with ``mdp_solver = "vi"``, ``vi_tolerance`` [0.001] and ``vi_max_iterations`` [100], for
SARSOP ``precision`` [0.001], ``max_trials`` [none, sampling trials per solve] and ``timeout``
[none, seconds per solve; a timeout makes results depend on the machine's speed, so they are
no longer reproducible: prefer ``max_trials``].

A key that only applies to some values of another (``vi_tolerance`` to QMDP with value
iteration, ``drift`` to drifting users) applies to the conditions of its grid where it can and
is left out of the others (so ``solver = ["qmdp", "sarsop"]`` with ``vi_tolerance`` is fine);
a key that applies to no condition of its grid is an error, never silently ignored.

Beyond the paper (see :mod:`apomdp.exploration.strategies`): ``reward`` may name an exploration
strategy (``rmax``, ``mbie-eb``, ``beb``, ``psrl``, ``isvr-ig``, ``egreedy``, ``oracle``), whose
knobs go in a ``params`` table keyed by the reward (``[grid.params]`` then
``rmax = { m = 2 }``, ``beb = { beta_v = 40 }``; missing knobs take the tuned defaults of
:data:`apomdp.config.registry.TUNED_DEFAULTS`); ``oracle = true`` adds, per grid, the oracle on
the same scenario, users, seeds and iterations of its conditions, against which the report
measures regret and ``t_3 / t_3(oracle)``.

Names become objects through :mod:`apomdp.config.build` and :mod:`apomdp.config.registry`. A
solver the registry cannot build is not an error: its conditions carry an
:class:`~apomdp.experiments.grid.UnavailablePlanner` with the registry's reason, and are
reported as unavailable instead of run.

Every invalid spec raises :class:`SpecError` (a :class:`~apomdp.errors.ParseError`) whose
one-line message names the file and the field, e.g.
``paper.toml: grid[1].replan_every[0]: must be an integer >= 0, got -3``.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import itertools
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from apomdp.agent.agent import Planner
from apomdp.config import build, registry
from apomdp.config.fields import Knob, Surface
from apomdp.config.fields import knobs as surface_knobs
from apomdp.config.kinds import Flag, Kind, Text
from apomdp.config.options import Options, applies, unknown_key
from apomdp.errors import ParseError, ValidationError
from apomdp.experiments.condition import Condition
from apomdp.experiments.grid import GridEntry, UnavailablePlanner, condition_params
from apomdp.experiments.oracle import oracle_condition, oracle_key
from apomdp.formats.toml_file import parse_toml, read_toml_text
from apomdp.scenarios import BUILTIN, Scenario

#: Solvers a spec may name: the registry's plus the paper's (which may be unavailable).
PAPER_SOLVERS = ("qmdp", "sarsop")
#: Upper bound on the number of conditions one spec may expand to.
MAX_CONDITIONS = 10_000
#: The spec shipped with the package that reproduces the paper.
PAPER_SPEC = "paper.toml"


class SpecError(ParseError):
    """An invalid experiment spec.

    Parameters
    ----------
    source
        The spec's file name.
    path
        The offending field, e.g. ``"grid[1].replan_every[0]"`` (empty for the whole file).
    message
        What is wrong and what is allowed.
    """

    def __init__(self, source: str, path: str, message: str) -> None:
        self.source = source
        self.path = path
        super().__init__(f"{source}: {path}" if path else source, message)


def known_solvers() -> tuple[str, ...]:
    """Solver names accepted in a spec."""
    return tuple(dict.fromkeys((*registry.SOLVERS, *PAPER_SOLVERS)))


# ------------------------------------------------------------------- checks
class _Fail(Exception):
    def __init__(self, path: str, message: str) -> None:
        self.path = path
        self.message = message


#: Keys of a grid that are not knobs, and of the top level.
_GRID_ONLY = ("name", "params", "oracle")
_TOP_ONLY = ("name", "description", "grid", "params", "oracle")


def spec_knobs() -> dict[str, Knob]:
    """Grid keys in expansion order (the last varies fastest): the option table's spec knobs."""
    return {k.name: k for k in surface_knobs(Surface.SPEC)}


def _check(kind: Kind, value: Any, path: str) -> Any:
    try:
        return kind.check(value, path)
    except ValidationError as e:
        raise _Fail(path, e.message) from None


def _bool(v: Any, path: str) -> bool:
    return bool(_check(Flag(), v, path))


def _string(v: Any, path: str) -> str:
    return str(_check(Text(), v, path))


def _params(raw: Any, path: str) -> dict[str, dict[str, float]]:
    """A ``params`` table: ``{reward: {knob: number}}``, every knob checked."""
    if not isinstance(raw, dict):
        raise _Fail(path, "must be a table of reward = { knob = number, ... }")
    out: dict[str, dict[str, float]] = {}
    for reward, knobs in raw.items():
        if reward not in registry.REWARDS:
            raise _Fail(f"{path}.{reward}", registry.unknown_reward(reward).message)
        if not isinstance(knobs, dict):
            raise _Fail(f"{path}.{reward}", "must be a table of knob = number")
        for key, value in knobs.items():
            try:
                registry.check_params(reward, {key: value})
            except ValidationError as e:
                raise _Fail(f"{path}.{reward}.{key}", e.message) from None
        out[reward] = {k: float(v) for k, v in knobs.items()}
    return out


def _unknown(key: str, path: str, allowed: Sequence[str]) -> _Fail:
    e = unknown_key(key, path, allowed)
    return _Fail(path, e.message)


def _values(raw: Any, knob: Knob, path: str) -> list[Any]:
    """A key's value(s) as a checked, non-empty list without duplicates."""
    if isinstance(raw, list):
        if not raw:
            raise _Fail(path, "must not be an empty list")
        out = []
        for j, item in enumerate(raw):
            value = _check(knob.kind, item, f"{path}[{j}]")
            if value in out:
                raise _Fail(f"{path}[{j}]", f"duplicate value {item!r}")
            out.append(value)
        return out
    if isinstance(raw, dict):
        raise _Fail(path, "must be a value or a list of values, got a table")
    return [_check(knob.kind, raw, path)]


# ------------------------------------------------------------------- specs
@dataclass(frozen=True)
class ExperimentSpec:
    """A parsed spec: its grids expanded into conditions.

    Attributes
    ----------
    name, description
        From the spec (name defaults to the file name without ``.toml``).
    source
        The file name used in messages.
    text
        The TOML text (recorded in the results manifest).
    grids
        Grid names, in order.
    entries
        One :class:`~apomdp.experiments.grid.GridEntry` per condition, grid by grid, each
        grid in cross-product order.
    """

    name: str
    description: str
    source: str
    text: str
    grids: tuple[str, ...]
    entries: tuple[GridEntry, ...]

    @property
    def conditions(self) -> list[Condition]:
        """The conditions, in order (unavailable ones carry an ``UnavailablePlanner``)."""
        return [e.condition for e in self.entries]

    def with_trials(self, trials: int) -> ExperimentSpec:
        """The same spec with every condition's trial count replaced (``--trials``)."""
        if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
            raise ValidationError("trials", f"must be an integer >= 1, got {trials!r}")
        entries = tuple(
            GridEntry(dataclasses.replace(e.condition, trials=trials), e.grid) for e in self.entries
        )
        return dataclasses.replace(self, entries=entries)

    def select_solvers(self, solvers: Sequence[str]) -> ExperimentSpec:
        """The same spec with conditions of other solvers marked to be skipped (``--solver``).

        Skipped conditions are not run, but stay in the manifest and the report (and results
        stored by an earlier run are still reported).
        """
        known = known_solvers()
        for name in solvers:
            if name not in known:
                raise ValidationError(
                    "--solver", f"unknown solver {name!r} (choose from {', '.join(known)})"
                )
        reason = f"not selected (--solver {' '.join(solvers)})"
        entries = tuple(
            e if e.condition.solver_name in solvers else dataclasses.replace(e, skip=reason)
            for e in self.entries
        )
        return dataclasses.replace(self, entries=entries)

    def info(self) -> dict[str, Any]:
        """JSON-ready description for the results manifest."""
        seeds = sorted({e.condition.seed for e in self.entries})
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "grids": list(self.grids),
            "seed": seeds[0] if len(seeds) == 1 else seeds,
            "text": self.text,
        }


class _Builder:
    """Turns checked values into conditions, caching scenarios."""

    def __init__(self, source: str, base_dir: Path | None) -> None:
        self.source = source
        self.base_dir = base_dir
        self._scenarios: dict[str, Scenario] = {}

    def scenario(self, spec: str, path: str) -> Scenario:
        if spec not in self._scenarios:
            target = spec
            if spec not in BUILTIN and spec.lower().endswith(".toml"):
                p = Path(spec)
                if not p.is_absolute() and self.base_dir is not None:
                    p = self.base_dir / p
                target = str(p)
            try:
                self._scenarios[spec] = registry.scenario(target)
            except ValidationError as e:
                msg = e.message if e.field == "scenario" else str(e)
                raise _Fail(path, msg) from None
        return self._scenarios[spec]

    def condition(
        self,
        p: Mapping[str, Any],
        where: str,
        scen_path: str,
        params: Mapping[str, Mapping[str, float]] | None = None,
    ) -> Condition:
        sc = self.scenario(p["scenario"], scen_path)
        reward = p["reward"]
        options = Options({**p, "params": (params or {}).get(reward)})
        try:
            planner: Planner = build.planner_of(options)
        except ValidationError as e:  # a solver this installation cannot build
            planner = UnavailablePlanner(p["solver"], e.message)
        try:
            return build.condition(options, sc, planner)
        except registry.ParamError as e:
            raise _Fail(f"{where}.params.{reward}.{e.field}", e.message) from None
        except ValidationError as e:
            raise _Fail(f"{where}.{e.field}", e.message) from None


def parse_spec(
    text: str, source: str = "spec.toml", base_dir: Path | None = None
) -> ExperimentSpec:
    """Parse and validate a spec's TOML text and expand its grids.

    Parameters
    ----------
    text
        The TOML content.
    source
        File name for messages (``paper.toml``).
    base_dir
        Folder against which relative scenario ``.toml`` paths are resolved.

    Raises
    ------
    SpecError
        For malformed TOML (including nesting deeper than
        :data:`~apomdp.formats.toml_file.MAX_TOML_NESTING` and integers outside TOML's 64-bit
        range), unknown keys, wrong types, out-of-range numbers, unknown names, empty lists and
        impossible combinations, naming the field.
    """
    try:
        data = parse_toml(text, source)
    except ParseError as e:
        raise SpecError(source, "", e.message) from None
    try:
        return _parse(data, text, source, base_dir)
    except _Fail as f:
        raise SpecError(source, f.path, f.message) from None


def _parse(data: dict[str, Any], text: str, source: str, base_dir: Path | None) -> ExperimentSpec:
    fields = spec_knobs()  # the table, read once per spec
    grid_keys = (*_GRID_ONLY, *fields)
    top_keys = (*_TOP_ONLY, *fields)
    for key in data:
        if key not in top_keys:
            raise _unknown(key, key, top_keys)
    default_name = source.rsplit("/", 1)[-1].removesuffix(".toml") or "spec"
    name = _string(data.get("name", default_name), "name")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise _Fail("description", f"must be a string, got {desc!r}")
    defaults = {k: _values(data[k], fields[k], k) for k in fields if k in data}
    top_params = _params(data["params"], "params") if "params" in data else {}
    top_oracle = _bool(data.get("oracle", False), "oracle")
    grids = data.get("grid")
    if isinstance(grids, dict):
        grids = [grids]
    if grids is None:
        raise _Fail("grid", "missing: add at least one [[grid]] table")
    if not isinstance(grids, list) or not grids:
        raise _Fail("grid", "must be a non-empty list of [[grid]] tables")
    builder = _Builder(source, base_dir)
    names: list[str] = []
    entries: list[GridEntry] = []
    for i, g in enumerate(grids):
        where = f"grid[{i}]"
        if not isinstance(g, dict):
            raise _Fail(where, f"must be a table ([[grid]]), got {g!r}")
        for key in g:
            if key not in grid_keys:
                raise _unknown(key, f"{where}.{key}", grid_keys)
        gname = _string(g.get("name", f"grid{i}"), f"{where}.name")
        if gname in names:
            raise _Fail(f"{where}.name", f"duplicate grid name {gname!r}")
        names.append(gname)
        axes: dict[str, list[Any]] = {}
        origin: dict[str, str] = {}
        for key, fld in fields.items():
            if key in g:
                axes[key] = _values(g[key], fld, f"{where}.{key}")
                origin[key] = f"{where}.{key}" + ("[{}]" if isinstance(g[key], list) else "")
            elif key in defaults:
                axes[key] = defaults[key]
                origin[key] = key + ("[{}]" if isinstance(data[key], list) else "")
            else:
                axes[key] = [fld.default]
                origin[key] = f"{where}.{key}"
        n = math.prod(len(v) for v in axes.values())
        if len(entries) + n > MAX_CONDITIONS:
            raise _Fail(where, f"the spec expands to more than {MAX_CONDITIONS} conditions")
        params = {k: dict(v) for k, v in top_params.items()}
        if "params" in g:
            for reward, knobs in _params(g["params"], f"{where}.params").items():
                params.setdefault(reward, {}).update(knobs)
        with_oracle = _bool(g.get("oracle", top_oracle), f"{where}.oracle")
        given = [k for k in fields if k in g or k in defaults]
        applied: set[str] = set()
        grid_entries: list[GridEntry] = []
        for combo in itertools.product(*axes.values()):
            p = dict(zip(axes, combo, strict=True))
            for key in given:  # a key applies to the conditions it can apply to
                if applies(fields[key], p):
                    applied.add(key)
                else:
                    p[key] = fields[key].default
            scen_path = origin["scenario"].format(axes["scenario"].index(p["scenario"]))
            grid_entries.append(GridEntry(builder.condition(p, where, scen_path, params), gname))
        for key in given:  # ... and must apply to at least one
            rule = fields[key].applies
            if key not in applied and rule is not None:
                raise _Fail(origin[key].removesuffix("[{}]"), f"only applies {rule.text}")
        if with_oracle:
            grid_entries += _oracles(grid_entries, gname)
        entries += grid_entries
    return ExperimentSpec(name, desc, source, text, tuple(names), tuple(entries))


def _oracles(entries: Sequence[GridEntry], grid: str) -> list[GridEntry]:
    """One oracle per group of conditions sharing users, seeds, iterations and the number of
    value functions (see :data:`~apomdp.experiments.oracle.ORACLE_KEY`; most trials)."""
    groups: dict[str, Condition] = {}
    for e in entries:
        c = e.condition
        key = oracle_key(condition_params(c))
        if key not in groups or c.trials > groups[key].trials:
            groups[key] = c
    return [GridEntry(oracle_condition(c), grid) for c in groups.values()]


def load_spec(path: str | os.PathLike[str]) -> ExperimentSpec:
    """Read and parse a spec file (scenario paths resolve against its folder).

    Raises
    ------
    ValidationError
        If the file cannot be read; :class:`SpecError` if it is invalid.
    """
    p = Path(path)
    text = read_toml_text(p, "spec")
    return parse_spec(text, p.name, p.parent)


def packaged_spec_text(name: str = PAPER_SPEC) -> str:
    """The text of a spec shipped in :mod:`apomdp.specs`."""
    try:
        return importlib.resources.files("apomdp.specs").joinpath(name).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValidationError("spec", f"no packaged spec {name!r}") from None


def paper_spec() -> ExperimentSpec:
    """The paper's grid (``apomdp/specs/paper.toml``): Table 1 and Fig. 7."""
    return parse_spec(packaged_spec_text(PAPER_SPEC), PAPER_SPEC)
