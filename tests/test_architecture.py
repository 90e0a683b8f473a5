"""The layout's rules, checked on the source: no import cycles, imports point down the layers.

Every ``import`` in ``src/apomdp`` counts, including those inside functions and under
``TYPE_CHECKING`` (a lazy import still couples two modules).
"""

from __future__ import annotations

import ast
import functools
import importlib
import re
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "apomdp"

#: Layers, lowest first (docs/design.md §2). A module may import its own layer and those below.
LAYERS = (
    ("apomdp.errors", "apomdp.text", "apomdp.srv", "apomdp.msg"),  # srv, msg: ROS 1 messages
    ("apomdp.problem",),
    ("apomdp.learning", "apomdp.beliefs"),
    ("apomdp.priors", "apomdp.rewards"),
    ("apomdp.exploration",),
    ("apomdp.solvers", "apomdp.formats", "apomdp.policies"),
    ("apomdp.agent", "apomdp.scenarios"),
    ("apomdp.simulation",),
    ("apomdp.experiments",),
    ("apomdp.config", "apomdp.report", "apomdp.specs"),
    # a study's definition (its file, design, instruments, statistics) is below the service;
    # its data (answers, export, analysis, report) above it
    tuple(
        f"apomdp.studies.{m}"
        for m in ("spec", "design", "instruments", "instrument_defs", "length", "statistics")
    ),
    ("apomdp.service",),
    ("apomdp.client", "apomdp.studies", "apomdp.recordings"),
    ("apomdp.http", "apomdp.frontends"),
    ("apomdp.cli", "apomdp.server"),  # server: the entry point python -m apomdp.server
)


def module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


@functools.cache
def imports() -> dict[str, set[str]]:
    """Module -> the apomdp modules it imports (anywhere in its body)."""
    modules = {module_name(p): p for p in SRC.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        found: set[str] = set()
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*up, base] if base else up)
                targets = [base] + [f"{base}.{a.name}" for a in node.names]
            for t in targets:
                while t and t not in modules:
                    t = t.rsplit(".", 1)[0] if "." in t else ""
                if t and t != name and not name.startswith(t + "."):  # a package's own parts
                    found.add(t)
        graph[name] = found
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def layer(module: str) -> int | None:
    if module.endswith(".__main__"):  # entry points (python -m apomdp.server) sit on top
        return None
    for i, prefixes in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return i
    return None


def test_the_import_graph_has_no_cycles():
    # The package's __init__ re-exports (it imports everything, nothing imports it back).
    graph = {k: {m for m in v if m != "apomdp"} for k, v in imports().items()}
    assert cycles(graph) == []


def test_imports_point_down_the_layers():
    wrong = []
    for module, targets in imports().items():
        own = layer(module)
        if own is None:  # apomdp/__init__.py, the public API, sits on top
            continue
        for t in targets:
            theirs = layer(t)
            if theirs is not None and theirs > own:
                wrong.append(f"{module} -> {t}")
    assert wrong == []


#: The core: the packages of pure numpy models and algorithms (no I/O, no edges).
CORE = ("problem", "learning", "beliefs", "priors", "rewards", "exploration")


def test_the_core_does_no_io_and_knows_no_edges():
    forbidden = ("sqlite3", "fastapi", "matplotlib", "pyarrow", "argparse", "tomllib", "rich")
    paths = [p for package in CORE for p in (SRC / package).rglob("*.py")]
    assert len(paths) > 25
    for path in paths:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
                names.append(getattr(node, "module", "") or "")
                assert not any(n.split(".")[0] in forbidden for n in names), path.name
            assert not (isinstance(node, ast.Call) and getattr(node.func, "id", "") == "print")


def test_import_apomdp_loads_no_numba_and_the_help_no_solver():
    code = (
        "import sys, apomdp\n"
        "assert 'numba' not in sys.modules, 'numba imported by import apomdp'\n"
        "assert apomdp.SARSOPSolver.__name__ == 'SARSOPSolver'  # lazily, on first use\n"
        "assert 'numba' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    help_code = (
        "import sys\n"
        "from apomdp.cli.main import build_parser\n"
        "build_parser()\n"
        "assert 'numba' not in sys.modules, 'the CLI parser imported numba'\n"
    )
    subprocess.run([sys.executable, "-c", help_code], check=True)


def _depends_on(package: str) -> set[str]:
    """The top-level apomdp packages that ``package``'s modules import (itself excluded)."""
    found: set[str] = set()
    for module, targets in imports().items():
        if module == package or module.startswith(package + "."):
            found |= {".".join(t.split(".")[:2]) for t in targets}
    return found - {package}


def _third_party(package: str) -> set[str]:
    """The top-level names of everything ``package``'s modules import."""
    names: set[str] = set()
    for path in (SRC / package.split(".", 1)[1].replace(".", "/")).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                names.add(node.module.split(".")[0])
    return names


def test_the_service_knows_neither_the_simulator_the_experiments_nor_http():
    deps = _depends_on("apomdp.service")
    assert not deps & {"apomdp.simulation", "apomdp.experiments", "apomdp.http"}, deps
    assert "apomdp.problem" in deps and "apomdp.scenarios" in deps  # the check sees its imports
    web = {"fastapi", "starlette", "uvicorn", "pydantic", "httpx"}
    assert not _third_party("apomdp.service") & web


def test_the_solvers_depend_on_the_problem_model_only():
    assert _depends_on("apomdp.solvers") <= {"apomdp.problem", "apomdp.policies", "apomdp.errors"}
    assert _depends_on("apomdp.policies") <= {"apomdp.problem", "apomdp.formats", "apomdp.errors"}


#: Packages that are generated (ROS 1 messages) or package data, not code with a public API.
NOT_API = {"msg", "srv", "specs"}


def test_every_sub_package_says_its_job_and_exports_its_names():
    packages = sorted(
        p.parent
        for p in SRC.rglob("__init__.py")
        if p.parent != SRC and p.parent.name not in NOT_API
    )
    assert len(packages) >= 25
    for path in packages:
        name = module_name(path / "__init__.py")
        tree = ast.parse((path / "__init__.py").read_text(encoding="utf-8"))
        doc = ast.get_docstring(tree)
        assert doc and len(doc.split()) >= 8, f"{name}: no docstring saying its job"
        package = importlib.import_module(name)
        exported = getattr(package, "__all__", None)
        assert exported, f"{name}: no __all__"
        assert len(set(exported)) == len(exported), name
        for item in exported:
            assert getattr(package, item) is not None, f"{name}.{item}"


def test_import_apomdp_keeps_its_names_and_gains_the_buried_ones():
    import apomdp

    for name in apomdp.__all__:
        assert getattr(apomdp, name) is not None, name
    before = {  # the public names of import apomdp before the layout by jobs (issue 32)
        "ISVR", "MSVR", "SVR", "ActionSpace", "AgentSetup", "AlphaPOMDPAgent",
        "AlphaVectorPolicy", "ApomdpError", "Condition", "ConditionResult", "DenseTransitions",
        "Every", "ExactObservation", "FixedReward", "Growing", "Learning", "Never",
        "NoisyObservation", "PBVISolver", "ParseError", "PointBeliefSmoothing", "PolicyIteration",
        "QMDPSolver", "SARSOPSolver", "Scenario", "StateSpace", "StateValueFamily",
        "StateValueReward", "TabularPOMDP", "TransitionCounts", "TransitionOperator",
        "ValidationError", "ValueFunction", "ValueIteration", "ValueTables", "__version__",
        "build_agent", "from_period", "load_scenario", "read_pomdp", "run_condition",
        "write_pomdp",
    }  # fmt: skip
    assert before <= set(apomdp.__all__)


_REFERENCE = re.compile(
    r":(?:mod|class|func|data|meth|attr|exc):`(?:[^`<]*<)?~?(apomdp\.[A-Za-z0-9_.]+)>?`"
)


def _resolves(ref: str) -> bool:
    parts = ref.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for attribute in parts[i:]:
                obj = getattr(obj, attribute)
        except AttributeError:
            return False
        return True
    return False


def test_every_cross_reference_in_a_docstring_names_a_real_object():
    refs = {
        (m.group(1), path.relative_to(SRC).as_posix())
        for path in SRC.rglob("*.py")
        for m in _REFERENCE.finditer(path.read_text(encoding="utf-8"))
    }
    assert len(refs) > 300
    assert sorted(r for r in refs if not _resolves(r[0])) == []
