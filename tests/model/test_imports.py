"""No import cycle in the package: read from the source (every import statement, also those inside
functions), so a cycle broken only by a late import inside a function still counts.

Importing ``a.b.c`` runs ``a/b/__init__.py`` first, so a module that imports a submodule depends on
every package above it too, except the packages above the importer itself (those have run
already). That is what makes "operator inside ``model/theory/``" a cycle: the NE solver importing
``theory.operator`` would run ``theory/__init__``, which imports the periodic loop, which imports
the NE solver.
"""
import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[2] / "robots_nash"

#: Cycles tolerated (none).
KNOWN_CYCLES: set[frozenset[str]] = set()


def _modules(root: Path) -> dict[str, tuple[Path, bool]]:
    """Dotted name -> (file, is a package) for every ``.py`` below ``root`` (a package directory)."""
    out = {}
    for path in root.rglob("*.py"):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        out[".".join(parts[:-1] if is_pkg else parts)] = (path, is_pkg)
    return out


def _named(node: ast.AST, package: str, mods: dict) -> list[str]:
    """The modules an import statement names, relative imports resolved against ``package``."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if not isinstance(node, ast.ImportFrom):
        return []
    base = node.module or ""
    if node.level:
        parts = package.split(".")
        base = ".".join(parts[:len(parts) - node.level + 1] + ([node.module] if node.module else []))
    # ``from pkg import name``: the submodule pkg.name when there is one, else pkg itself
    return [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]


def import_graph(root: Path) -> dict[str, set[str]]:
    """Module -> the modules of the package that importing it runs (see the module docstring)."""
    mods = _modules(root)
    top = root.name
    graph = {}
    for name, (path, is_pkg) in mods.items():
        package = name if is_pkg else name.rpartition(".")[0]
        above = {".".join(name.split(".")[:i]) for i in range(1, name.count(".") + 1)}
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            for target in _named(node, package, mods):
                while target and target not in mods:  # ``from .x import y`` where y is a name in x
                    target = target.rpartition(".")[0]
                if target != top and not target.startswith(top + "."):
                    continue
                parts = target.split(".")
                deps |= {".".join(parts[:i]) for i in range(1, len(parts) + 1)} - above - {name}
        graph[name] = deps
    return graph


def cycles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components with more than one module (Tarjan, iteratively)."""
    index, low, on_stack, stack, found = {}, {}, set(), [], []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = set()
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.add(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    found.append(frozenset(comp))
    return found


def _write(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    return root / "pkg"


# the nash <-> theory layout of a2da818, and the two ways of splitting theory.py
LATE_IMPORT = {"pkg/__init__.py": "", "pkg/nash.py": "def solve():\n    from .theory import lip\n",
               "pkg/theory.py": "from .nash import solve\n"}
OPERATOR_INSIDE = {"pkg/__init__.py": "", "pkg/nash.py": "from .theory.operator import lip\n",
                   "pkg/theory/__init__.py": "from .operator import lip\nfrom .periodic import loop\n",
                   "pkg/theory/operator.py": "lip = 1\n", "pkg/theory/periodic.py": "from ..nash import solve\n"}
OPERATOR_BESIDE = {"pkg/__init__.py": "", "pkg/nash.py": "from .operator import lip\n",
                   "pkg/operator.py": "lip = 1\n",
                   "pkg/theory/__init__.py": "from ..operator import lip\nfrom .periodic import loop\n",
                   "pkg/theory/periodic.py": "from ..nash import solve\nfrom ..operator import lip\n"}


@pytest.mark.parametrize("files, expected", [
    (LATE_IMPORT, [{"pkg.nash", "pkg.theory"}]),
    (OPERATOR_INSIDE, [{"pkg.nash", "pkg.theory", "pkg.theory.periodic"}]),
    (OPERATOR_BESIDE, []),
])
def test_the_check_finds_a_late_import_and_a_package_init_cycle(tmp_path, files, expected):
    assert [set(c) for c in cycles(import_graph(_write(tmp_path, files)))] == expected


def test_no_import_cycle_in_model():
    """The NE solver and the theory both import the operator; neither imports back."""
    graph = import_graph(PKG)
    assert "robots_nash.model.theory" not in graph["robots_nash.model.nash"]
    assert "robots_nash.model.nash" in graph["robots_nash.model.theory.periodic"]
    assert [c for c in cycles(graph) if any(m.startswith("robots_nash.model") for m in c)] == []


def test_no_import_cycle_in_the_package():
    assert set(cycles(import_graph(PKG))) - KNOWN_CYCLES == set()
