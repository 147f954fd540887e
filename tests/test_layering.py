"""Layering: imports point down the stack, no cycles, heavy deps at the edges.

Every module under ``twin/`` is found on disk (new files included), its imports are read with
``ast`` (module-level and function-level), and each is mapped to its layer by :data:`RANKS`.
A module outside every known layer fails the test, so a new folder must be placed on purpose.
"""

from __future__ import annotations

import ast
import functools
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent / "twin"

#: Layers bottom to top: a module may import its own layer and the layers below.
RANKS = {
    "twin": 0,  # the package itself: its version only
    "twin.errors": 0,
    "twin.versions": 0,  # provenance: installed distributions' versions (stdlib only)
    "twin.config": 1,
    "twin.plant": 2,
    "twin.control": 3,
    "twin.io": 4,
    "twin.sim": 5,
    "twin.studies": 6,
    # the interfaces to outside tools: they build on sim and studies, the CLI builds on them
    "twin.linear": 6,  # python-control systems (extra twin[control])
    "twin.gym": 6,  # Gymnasium environments (extra twin[gym])
    "twin.fmu": 6,  # FMI 2.0 co-simulation export (extra twin[fmi])
    "twin.cli": 7,
}
#: Old import paths kept for one release (each warns); above everything, imported by nothing.
DEPRECATED = {
    "twin.params", "twin.model", "twin.disturbance", "twin.observer", "twin.controller",
    "twin.gains", "twin.baselines", "twin.synthesis", "twin.simulate", "twin.fast",
    "twin.kernels", "twin.metrics", "twin.plotting", "twin.progress", "twin.recording",
    "twin.sidecar", "twin.crosscheck", "twin.reproduce", "twin.campaign", "twin.bench",
    "twin.engines", "twin.engines.reference", "twin.engines.mujoco", "twin.engines.native",
}
DEPRECATED_RANK = 99

HEAVY = ("mujoco", "cvxpy", "rerun", "matplotlib", "numba", "pandas", "pyarrow", "dask")
#: The only modules that may import each heavy dependency at module level.
HEAVY_EDGES = {
    "mujoco": {"twin.plant.engines.mujoco", "twin.plant.engines.native"},
    "cvxpy": {"twin.control.synthesis.lmi", "twin.control.synthesis.solve",
              "twin.control.synthesis.verification", "twin.control.synthesis.analysis",
              "twin.control.synthesis.problem", "twin.control.planning.problem"},
    "rerun": set(),  # twin.io.recording imports it inside functions only
    "matplotlib": {"twin.io.figures"},
    "numba": {"twin.sim.kernels"},
    "pandas": set(),
    "pyarrow": set(),  # twin.io.logs imports it inside functions only (Parquet logs)
    "dask": set(),
}
#: Modules a light layer may hold that load a heavy dependency (the edges above, by package).
EDGE_MODULES = ({m for edges in HEAVY_EDGES.values() for m in edges}
                | {"twin.control.synthesis", "twin.control.planning"})


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(ROOT.rglob("*.py"))}
PACKAGES = {_module_name(p) for p in ROOT.rglob("__init__.py")}


def rank(module: str) -> int | None:
    """The layer of ``module``: deprecated shims, else its longest prefix in :data:`RANKS`."""
    if module in DEPRECATED:
        return DEPRECATED_RANK
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        prefix = ".".join(parts[:n])
        if prefix in RANKS:
            return RANKS[prefix]
    return None


@functools.cache
def _tree(module: str) -> ast.Module:
    return ast.parse(MODULES[module].read_text(encoding="utf-8"))


def _resolve(module: str, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".") if module in PACKAGES else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join([*base, node.module] if node.module else base)


def imports(module: str, *, module_level_only: bool = False) -> set[str]:
    """The ``twin`` modules ``module`` imports (``from pkg import sub`` counts as ``pkg.sub``)."""
    tree = _tree(module)
    if module_level_only:
        nodes = []
        for stmt in tree.body:
            if isinstance(stmt, ast.If) and "TYPE_CHECKING" in ast.unparse(stmt.test):
                continue
            if not isinstance(stmt, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                nodes.extend(ast.walk(stmt))
    else:
        nodes = list(ast.walk(tree))
    out: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, node)
            for a in node.names:
                sub = f"{target}.{a.name}"
                out.add(sub if sub in MODULES else target)
    return {m for m in out if m == "twin" or m.startswith("twin.")}


def _heavy_imports(module: str) -> set[str]:
    tree = _tree(module)
    out = set()
    for stmt in tree.body:
        for node in ast.walk(stmt) if not isinstance(
                stmt, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef) else ():
            if isinstance(node, ast.Import):
                out.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                out.add(node.module.split(".")[0])
    return out & set(HEAVY)


def test_the_scan_finds_the_layers_and_the_shims():
    """Guards the test itself: the walk sees every layer, the new modules and the old paths."""
    layers = {rank(m) for m in MODULES}
    assert set(RANKS.values()) <= layers
    assert {"twin.sim.trajectory", "twin.cli.simulate", "twin.control.synthesis.lmi"} <= set(
        MODULES)
    assert set(MODULES) >= DEPRECATED


@pytest.mark.parametrize("module", sorted(MODULES))
def test_every_module_is_in_a_known_layer(module):
    assert rank(module) is not None, (
        f"{module} is in no layer of tests/test_layering.py RANKS; place it in one")


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_point_down_the_stack(module):
    """Module- and function-level imports: own layer or below; old paths only from old paths."""
    own = rank(module)
    up = sorted(m for m in imports(module) if (rank(m) is None or rank(m) > own))
    assert not up, f"{module} (layer {own}) imports {', '.join(f'{m} ({rank(m)})' for m in up)}"


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a path [a, b, ..., a], or None (iterative DFS)."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    for start in sorted(graph):
        if state.get(start):
            continue
        stack = [(start, iter(sorted(graph[start])))]
        path = [start]
        state[start] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
                path.pop()
            elif state.get(nxt) == 1:
                return [*path[path.index(nxt):], nxt]
            elif not state.get(nxt):
                state[nxt] = 1
                stack.append((nxt, iter(sorted(graph.get(nxt, ())))))
                path.append(nxt)
    return None


def test_find_cycle_reports_a_cycle_and_accepts_a_dag():
    """Negative control of the cycle check: it must find a planted cycle."""
    assert _find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_no_import_cycle_between_modules():
    graph = {m: {t for t in imports(m, module_level_only=True) if t in MODULES and t != m}
             for m in MODULES}
    cycle = _find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


@pytest.mark.parametrize("dependency", HEAVY)
def test_each_heavy_dependency_is_imported_by_its_edge_modules_only(dependency):
    importers = {m for m in MODULES if m not in DEPRECATED and dependency in _heavy_imports(m)}
    assert importers <= HEAVY_EDGES[dependency], (
        f"{dependency} imported at module level by {sorted(importers - HEAVY_EDGES[dependency])}")


@pytest.mark.parametrize("package", ["twin.config", "twin.plant", "twin.control", "twin.io",
                                     "twin.sim", "twin.studies", "twin.cli"])
def test_light_layers_import_no_heavy_dependency(package):
    """Importing every module of the layer (except its named edge modules) loads none of HEAVY."""
    names = sorted(m for m in MODULES
                   if (m == package or m.startswith(package + ".")) and m not in EDGE_MODULES
                   and not any(m.startswith(e + ".") for e in EDGE_MODULES)
                   and not m.endswith("__main__"))
    assert names
    code = (f"import importlib, sys\nfor m in {names!r}: importlib.import_module(m)\n"
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))")
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True).stdout.strip()
    assert loaded == "", f"importing {package} loads {loaded}"
