"""The house rules of docs/design.md: the layers import downwards only, with no cycle (lazy,
function-level imports included); no source file over 600 lines; no function over 60 lines."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "mjnmpc"

# Lowest first: a module may import its own layer and the layers below it, never above.
LAYERS = [
    ("base", ("_lazy", "_mujoco", "errors", "types", "files", "cache", "fields", "signals")),
    ("robot", ("robot",)),
    ("world", ("world",)),
    ("model", ("model",)),
    ("control", ("control",)),
    ("scenario", ("scenario",)),
    ("sim", ("sim",)),
    ("runlog", ("runlog",)),
    ("viz", ("viz",)),
    ("api", ("api",)),
    ("studies", ("studies",)),
    ("cli", ("cli",)),
    ("package", ("__init__",)),
]


def _modules() -> dict[str, Path]:
    out = {}
    for path in SRC.rglob("*.py"):
        parts = path.relative_to(SRC.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _layer(module: str) -> int:
    rest = module.split(".")[1:] or ["__init__"]
    for rank, (_, heads) in enumerate(LAYERS):
        if rest[0] in heads:
            return rank
    raise AssertionError(f"{module} is in no layer: add it to tests/test_house.py LAYERS")


def _imports(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Every mjnmpc module each module imports, at any depth of its code."""
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        deps: set[str] = set()
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*up, base] if base else up)
                found = [
                    f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                    for a in node.names
                ]
            else:
                continue
            for dep in found:
                while dep and dep not in modules:
                    dep = dep.rpartition(".")[0]
                if dep.startswith("mjnmpc") and dep != name:
                    deps.add(dep)
        graph[name] = deps
    return graph


def test_every_import_points_down_or_sideways():
    """No module imports a module of a higher layer (lazy imports included)."""
    graph = _imports(_modules())
    up = [f"{m} -> {d}" for m, deps in graph.items() for d in deps if _layer(d) > _layer(m)]
    assert not up, "upward imports: " + "; ".join(sorted(up))


def test_no_import_cycle():
    """The module graph (lazy imports included; a package's __init__ aside, which only
    re-exports) has no cycle."""
    graph = {
        m: {d for d in deps if not _is_package(d)}
        for m, deps in _imports(_modules()).items()
        if not _is_package(m)
    }
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


def _is_package(module: str) -> bool:
    return (SRC.parent / module.replace(".", "/") / "__init__.py").is_file()


def test_readme_is_a_front_page_whose_links_resolve():
    """README.md is at most 250 lines, links the scenario file reference, and every relative
    link of it names a file of the repository."""
    import re

    root = SRC.parents[1]
    text = (root / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    assert "(docs/guide/scenarios.md)" in text
    links = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text)
    missing = [x for x in links if "://" not in x and not (root / x).exists()]
    assert not missing, missing


MAX_FILE_LINES = 600  # issue #23: no file in src/ over 600 lines (generated C aside: not .py)
MAX_FUNCTION_LINES = 60  # issue #23: no function over 60 lines, its docstring included


def test_no_file_over_600_lines():
    long = {
        str(p.relative_to(SRC)): n
        for p in SRC.rglob("*.py")
        if (n := p.read_text(encoding="utf-8").count("\n")) > MAX_FILE_LINES
    }
    assert not long, f"files over {MAX_FILE_LINES} lines: {long}"


def test_no_function_over_60_lines():
    long = {}
    for p in SRC.rglob("*.py"):
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long[f"{p.relative_to(SRC)}:{node.lineno} {node.name}"] = n
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines: {long}"
