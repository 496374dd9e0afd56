"""The package's layers: imports point down only, and the math never imports MuJoCo or draws."""
import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "robots_nash"
ORDER = ["model", "sim", "physics", "render", "app", "env"]  # each may import only those before it


def _imports(path: Path) -> set[str]:
    """Absolute names of the robots_nash modules ``path`` imports (relative imports resolved)."""
    mod = path.relative_to(PKG.parent).with_suffix("").parts
    pkg = list(mod if path.name == "__init__.py" else mod[:-1])
    if path.name == "__init__.py":
        pkg = list(mod[:-1])
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = pkg[:len(pkg) - node.level + 1]
            target = ".".join(base + ([node.module] if node.module else []))
            out |= {target} if node.module else {f"{target}.{a.name}" for a in node.names}
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("robots_nash"):
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
    return out


@pytest.mark.parametrize("layer", ORDER)
def test_imports_point_down_only(layer):
    allowed = set(ORDER[:ORDER.index(layer) + 1])
    for path in (PKG / layer).rglob("*.py"):
        for name in _imports(path):
            parts = name.split(".")
            if parts[0] == "robots_nash" and len(parts) > 1 and parts[1] in ORDER:
                assert parts[1] in allowed, f"{path.relative_to(PKG)} imports {name}"


def test_the_math_and_the_loop_never_import_mujoco_or_draw():
    for layer in ("model", "sim"):
        for path in (PKG / layer).rglob("*.py"):
            roots = {n.split(".")[0] for n in _imports(path)}
            assert not roots & {"mujoco", "matplotlib", "imageio", "PIL", "rich"}, path


@pytest.mark.slow
def test_importing_the_package_imports_no_mujoco():
    code = "import sys, robots_nash, robots_nash.sim; print('mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_every_module_declares_its_public_names():
    for path in PKG.rglob("*.py"):
        if path.name != "__main__.py":
            assert "__all__" in path.read_text(), path.relative_to(PKG)


#: The size targets of the codebase (issue 26); cyclomatic complexity is ruff's C901 (pyproject.toml),
#: which ``.ci/run`` checks.
MAX_MODULE_LINES, MAX_FUNCTION_LINES = 600, 80


def test_modules_and_functions_stay_small():
    too_big = []
    for path in PKG.rglob("*.py"):
        src = path.read_text()
        if len(src.splitlines()) >= MAX_MODULE_LINES:
            too_big.append(f"{path.relative_to(PKG)}: {len(src.splitlines())} lines")
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines >= MAX_FUNCTION_LINES:
                    too_big.append(f"{path.relative_to(PKG)}:{node.lineno} {node.name}: {lines} lines")
    assert not too_big, too_big
