"""The import graph runs one way (docs/architecture.md): no cycles, counting imports inside
functions; the FE layer never imports the robot layers; the robot model never imports the
gymnasium layer or anything above it; `envs` never imports what sits above it."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fe_surrogate", "crawler", "envs")
MAX_MODULES_PER_PACKAGE = 16
MAX_MODULE_LINES = 700

# Sub-packages of crawler above envs (they may import it); everything else of crawler is below.
ABOVE_ENVS = ("crawler.gaits", "crawler.experiments", "crawler.report", "crawler.cli", "crawler.__main__")


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            out[name.removesuffix(".__init__")] = path
    return out


MODULES = _modules()


def _resolve(target: str) -> str | None:
    while target and target not in MODULES:
        target = target.rpartition(".")[0]
    return target or None


def _imports(name: str, path: Path) -> set[str]:
    """Project modules `name` imports, at module level or inside functions."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            targets = [f"{base}.{alias.name}" for alias in node.names] + [base]
        else:
            continue
        for target in targets:
            resolved = _resolve(target)
            if resolved and resolved != name:
                found.add(resolved)
                break
    return found


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _in(name: str, prefixes) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def test_the_graph_sees_the_known_edges():
    """The reader is not blind: edges that must exist are found (a reader that finds nothing passes everything)."""
    assert "crawler.robot.params" in GRAPH["crawler.robot.mjcf"]
    assert "crawler.robot.scene" in GRAPH["envs.crawler_v0"]
    assert "fe_surrogate.law.force_law" in GRAPH["crawler.robot.law"]
    assert len(MODULES) > 60


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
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

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycles():
    assert _cycles(GRAPH) == []


def _violations(source_prefixes, forbidden_prefixes, exempt=()):
    return sorted(f"{m} -> {t}" for m, targets in GRAPH.items() if _in(m, source_prefixes) and not _in(m, exempt)
                  for t in targets if _in(t, forbidden_prefixes))


def test_fe_layer_never_imports_the_robot_layers():
    assert _violations(("fe_surrogate",), ("crawler", "envs")) == []


def test_robot_model_never_imports_envs_or_what_sits_above():
    assert _violations(("crawler",), ("envs",) + ABOVE_ENVS, exempt=ABOVE_ENVS) == []


def test_envs_never_imports_what_sits_above_it():
    assert _violations(("envs",), ABOVE_ENVS) == []


def test_robot_layers_take_only_the_force_law_from_the_fe_layer():
    # and the layer-neutral output-path checks (standard library only, no FE) the command lines share
    allowed = ("fe_surrogate.law.force_law", "fe_surrogate.law.kernel", "fe_surrogate.law.equilibrium",
               "fe_surrogate.law", "fe_surrogate", "fe_surrogate.numerics.paths")
    bad = sorted(f"{m} -> {t}" for m, targets in GRAPH.items() if _in(m, ("crawler", "envs"))
                 for t in targets if _in(t, ("fe_surrogate",)) and t not in allowed)
    assert bad == []


@pytest.mark.parametrize("package", sorted({n.rpartition(".")[0] for n in MODULES} - {""}))
def test_packages_stay_small(package):
    direct = [n for n in MODULES if n.rpartition(".")[0] == package and MODULES[n].name != "__init__.py"]
    assert len(direct) <= MAX_MODULES_PER_PACKAGE, direct


def test_modules_stay_short():
    long = {n: len(p.read_text().splitlines()) for n, p in MODULES.items()}
    assert {n: k for n, k in long.items() if k > MAX_MODULE_LINES} == {}
