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

Other keys (defaults in brackets): ``users`` [``"deterministic"``] with ``support`` [all
states] and ``concentration`` [1.0] for ``"stochastic"`` users, ``discount`` [0.95],
``prior`` [0.001], ``info_weight`` [the reward's: 0 for SVR, 1 otherwise], ``mdp_solver``
[``"auto"``], ``vi_tolerance`` [0.001], ``vi_max_iterations`` [100], ``warm_start`` [true]
(QMDP), ``precision`` [0.001], ``max_trials`` [none, sampling trials per solve] and ``timeout``
[none, seconds per solve] (SARSOP; a timeout makes results depend on the machine's speed, so
they are no longer reproducible: prefer ``max_trials``).

Beyond the paper (see :mod:`apomdp.core.exploration`): ``reward`` may name an exploration
strategy (``rmax``, ``mbie-eb``, ``beb``, ``psrl``, ``isvr-ig``, ``egreedy``, ``oracle``), whose
knobs go in a ``params`` table keyed by the reward (``[grid.params]`` then
``rmax = { m = 2 }``, ``beb = { beta_v = 40 }``; missing knobs take the tuned defaults of
:data:`apomdp.config.registry.TUNED_DEFAULTS`); ``oracle = true`` adds, per grid, the oracle on
the same scenario, users, seeds and iterations of its conditions, against which the report
measures regret and ``t_3 / t_3(oracle)``. More users: ``"noisy"`` (``noise_share`` [0.3],
``noise_support`` [3]), ``"drifting"`` (``drift`` [0.01]) and ``"abrupt"`` (``change_at``
[50]). Learning: ``forgetting`` [1.0: none] with ``forgetting_mode`` [``"pair"``] or
``"global"``, ``window`` [none] and ``factored`` [false] (parents from the scenario file's
``[parents]`` table, else each variable its own).

Names become objects through :mod:`apomdp.config.registry`. A solver the paper used but the
registry cannot build yet (``"sarsop"``) is not an error: its conditions carry an
:class:`~apomdp.experiments.grid.UnavailablePlanner` with the registry's reason, and are
reported as unavailable instead of run. They are picked up as soon as
``registry.planner(name)`` works.

Every invalid spec raises :class:`SpecError` (a :class:`~apomdp.errors.ParseError`) whose
one-line message names the file and the field, e.g.
``paper.toml: grid[1].replan_every[0]: must be an integer >= 0, got -3``.
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib.resources
import itertools
import math
import os
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from apomdp.agent.agent import Planner
from apomdp.config import registry
from apomdp.errors import ParseError, ValidationError
from apomdp.experiments.condition import Condition
from apomdp.experiments.grid import GridEntry, UnavailablePlanner, condition_params
from apomdp.experiments.oracle import oracle_condition, oracle_key
from apomdp.simulation.scenarios import BUILTIN, Scenario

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
Check = Callable[[Any, str], Any]


class _Fail(Exception):
    def __init__(self, path: str, message: str) -> None:
        self.path = path
        self.message = message


def _int(lo: int, hi: int | None = None) -> Check:
    rng = f">= {lo}" if hi is None else f"in {lo}..{hi}"

    def check(v: Any, path: str) -> int:
        ok = isinstance(v, int) and not isinstance(v, bool)
        if not ok or v < lo or (hi is not None and v > hi):
            raise _Fail(path, f"must be an integer {rng}, got {v!r}")
        return int(v)

    return check


def _float(lo: float, hi: float, lo_open: bool = False, hi_open: bool = False) -> Check:
    rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"

    def check(v: Any, path: str) -> float:
        if not isinstance(v, int | float) or isinstance(v, bool):
            raise _Fail(path, f"must be a number in {rng}, got {v!r}")
        x = float(v)
        ok = (
            math.isfinite(x)
            and (x > lo if lo_open else x >= lo)
            and (x < hi if hi_open else x <= hi)
        )
        if not ok:
            raise _Fail(path, f"must be a number in {rng}, got {v!r}")
        return x

    return check


def _choice(names: Callable[[], Sequence[str]], what: str) -> Check:
    def check(v: Any, path: str) -> str:
        allowed = tuple(names())
        if not isinstance(v, str):
            raise _Fail(path, f"must be a string naming a {what} ({', '.join(allowed)}), got {v!r}")
        if v not in allowed:
            raise _Fail(path, f"unknown {what} {v!r} (choose from {', '.join(allowed)})")
        return v

    return check


def _reward(v: Any, path: str) -> str:
    if not isinstance(v, str):
        raise _Fail(
            path, f"must be a string naming a reward ({', '.join(registry.REWARDS)}), got {v!r}"
        )
    if v not in registry.REWARDS:
        raise _Fail(path, registry.unknown_reward(v).message)
    return v


def _bool(v: Any, path: str) -> bool:
    if not isinstance(v, bool):
        raise _Fail(path, f"must be true or false, got {v!r}")
    return v


def _string(v: Any, path: str) -> str:
    if not isinstance(v, str) or not v.strip():
        raise _Fail(path, f"must be a non-empty string, got {v!r}")
    return v


@dataclass(frozen=True)
class _Field:
    check: Check
    default: Any


#: Grid keys in expansion order (the last varies fastest), with their checks and defaults.
FIELDS: dict[str, _Field] = {
    "scenario": _Field(_string, "reduced"),
    "solver": _Field(_choice(known_solvers, "solver"), "qmdp"),
    "reward": _Field(_reward, "isvr"),
    "replan_every": _Field(_int(0), 1),
    "value_period": _Field(_int(0), 0),
    "observation_accuracy": _Field(_float(0.0, 1.0, lo_open=True), 1.0),
    "users": _Field(_choice(lambda: registry.USERS, "user model"), "deterministic"),
    "support": _Field(_int(1), None),
    "concentration": _Field(_float(0.0, 1e6, lo_open=True), 1.0),
    "noise_share": _Field(_float(0.0, 1.0), None),
    "noise_support": _Field(_int(1), None),
    "drift": _Field(_float(0.0, 1.0), None),
    "change_at": _Field(_int(1), None),
    "forgetting": _Field(_float(0.0, 1.0, lo_open=True), 1.0),
    "forgetting_mode": _Field(
        _choice(lambda: registry.FORGETTING_MODES, "forgetting mode"), "pair"
    ),
    "window": _Field(_int(1, 10**9), None),
    "factored": _Field(_bool, False),
    "discount": _Field(_float(0.0, 1.0, hi_open=True), 0.95),
    "prior": _Field(_float(0.0, 1e6, lo_open=True), 1e-3),
    "info_weight": _Field(_float(0.0, 1e6), None),
    "mdp_solver": _Field(_choice(lambda: registry.MDP_SOLVERS, "MDP solver"), "auto"),
    "vi_tolerance": _Field(_float(0.0, 1e6, lo_open=True), 1e-3),
    "vi_max_iterations": _Field(_int(1, 10**7), 100),
    "warm_start": _Field(_bool, True),
    "precision": _Field(_float(0.0, 1e6, lo_open=True), 1e-3),
    "timeout": _Field(_float(0.0, 1e9, lo_open=True), None),
    "max_trials": _Field(_int(1, 10**9), None),
    "trials": _Field(_int(1, 10**7), 1000),
    "iterations": _Field(_int(1, 10**7), 100),
    "seed": _Field(_int(0, 2**63 - 1), 0),
}
_GRID_KEYS = ("name", "params", "oracle", *FIELDS)
_TOP_KEYS = ("name", "description", "grid", "params", "oracle", *FIELDS)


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
    near = difflib.get_close_matches(key, allowed, n=1)
    hint = f"did you mean {near[0]!r}? " if near else ""
    return _Fail(path, f"unknown key ({hint}allowed: {', '.join(sorted(allowed))})")


def _values(raw: Any, field: _Field, path: str) -> list[Any]:
    """A key's value(s) as a checked, non-empty list without duplicates."""
    if isinstance(raw, list):
        if not raw:
            raise _Fail(path, "must not be an empty list")
        out = []
        for j, item in enumerate(raw):
            value = field.check(item, f"{path}[{j}]")
            if value in out:
                raise _Fail(f"{path}[{j}]", f"duplicate value {item!r}")
            out.append(value)
        return out
    if isinstance(raw, dict):
        raise _Fail(path, "must be a value or a list of values, got a table")
    return [field.check(raw, path)]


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
    """Turns checked values into conditions, caching scenarios and solver availability."""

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

    def planner(self, p: Mapping[str, Any]) -> Planner:
        mdp = registry.mdp_solver(p["mdp_solver"], p["vi_tolerance"], p["vi_max_iterations"])
        name = p["solver"]
        try:
            return registry.planner(
                name,
                mdp,
                warm_start=p["warm_start"],
                precision=p["precision"],
                timeout=p["timeout"],
                max_iterations=p["max_trials"],
            )
        except ValidationError as e:
            return UnavailablePlanner(name, e.message)

    def condition(
        self,
        p: Mapping[str, Any],
        where: str,
        scen_path: str,
        params: Mapping[str, Mapping[str, float]] | None = None,
    ) -> Condition:
        sc = self.scenario(p["scenario"], scen_path)
        if p["value_period"] and not sc.random_values:
            raise _Fail(
                f"{where}.value_period",
                f"scenario {sc.name!r} has fixed value functions; t_V(s) needs random ones (use 0)",
            )
        if p["support"] is not None and p["support"] > sc.n_states:
            raise _Fail(f"{where}.support", f"must be <= {sc.n_states} (the states of {sc.name!r})")
        if sc.is_mdp and p["users"] != "deterministic":
            raise _Fail(
                f"{where}.users",
                f"scenario {sc.name!r} has its own dynamics; users must be 'deterministic' "
                "(the default)",
            )
        knobs = (params or {}).get(p["reward"])
        try:
            reward = registry.reward_family(p["reward"], p["info_weight"], knobs, p["discount"])
        except ValidationError as e:
            field = "info_weight" if e.field == "info-weight" else f"params.{p['reward']}"
            raise _Fail(f"{where}.{field}", e.message) from None
        try:
            learning = registry.learning(
                p["prior"], p["forgetting"], p["forgetting_mode"], p["window"], p["factored"]
            )
            users = registry.users(
                p["users"],
                p["support"],
                p["concentration"],
                p["noise_share"],
                p["noise_support"],
                p["drift"],
                p["change_at"],
            )
            return Condition(
                scenario=sc,
                reward=reward,
                planner=self.planner(p),
                schedule=registry.schedule(p["replan_every"]),
                trials=p["trials"],
                iterations=p["iterations"],
                seed=p["seed"],
                users=users,
                discount=p["discount"],
                prior=p["prior"],
                value_period=p["value_period"],
                observation_accuracy=p["observation_accuracy"],
                solver_name=p["solver"],
                learning=learning,
            )
        except ValidationError as e:
            raise _Fail(f"{where}.{e.field.replace('-', '_')}", e.message) from None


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
        For malformed TOML, unknown keys, wrong types, out-of-range numbers, unknown names,
        empty lists and impossible combinations, naming the field.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SpecError(source, "", f"invalid TOML: {' '.join(str(e).split())}") from None
    try:
        return _parse(data, text, source, base_dir)
    except _Fail as f:
        raise SpecError(source, f.path, f.message) from None


def _parse(data: dict[str, Any], text: str, source: str, base_dir: Path | None) -> ExperimentSpec:
    for key in data:
        if key not in _TOP_KEYS:
            raise _unknown(key, key, _TOP_KEYS)
    default_name = source.rsplit("/", 1)[-1].removesuffix(".toml") or "spec"
    name = _string(data.get("name", default_name), "name")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise _Fail("description", f"must be a string, got {desc!r}")
    defaults = {k: _values(data[k], FIELDS[k], k) for k in FIELDS if k in data}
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
            if key not in _GRID_KEYS:
                raise _unknown(key, f"{where}.{key}", _GRID_KEYS)
        gname = _string(g.get("name", f"grid{i}"), f"{where}.name")
        if gname in names:
            raise _Fail(f"{where}.name", f"duplicate grid name {gname!r}")
        names.append(gname)
        axes: dict[str, list[Any]] = {}
        origin: dict[str, str] = {}
        for key, fld in FIELDS.items():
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
        grid_entries: list[GridEntry] = []
        for combo in itertools.product(*axes.values()):
            p = dict(zip(axes, combo, strict=True))
            scen_path = origin["scenario"].format(axes["scenario"].index(p["scenario"]))
            grid_entries.append(GridEntry(builder.condition(p, where, scen_path, params), gname))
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
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValidationError("spec", f"file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ValidationError("spec", f"cannot read {path}: {e}") from None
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
