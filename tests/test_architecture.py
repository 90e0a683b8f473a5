"""The layout's rules, checked on the source: no import cycles, imports point down the layers.

Every ``import`` in ``src/apomdp`` counts, including those inside functions and under
``TYPE_CHECKING`` (a lazy import still couples two modules).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "apomdp"

#: Layers, lowest first (DESIGN.md §2). A module may import its own layer and those below.
LAYERS = (
    ("apomdp.errors", "apomdp.srv", "apomdp.msg"),  # srv, msg: generated ROS 1 messages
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
