"""The wheel is what a user installs: it must hold every package and the MJCF templates.

Builds the wheel with ``pip wheel . --no-deps`` (the way a user or a package index would),
unpacks it, and loads a scene from the unpacked copy in a fresh interpreter, so a file that
exists only in the repository (and not in the wheel) fails here.
"""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q", "-w", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    (whl,) = out.glob("robots_nash-*.whl")
    return whl


def test_wheel_holds_every_module_and_the_mjcf_files(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    assert {"robots_nash/mjcf/arena.xml", "robots_nash/mjcf/robot.xml"} <= names
    source = {p.relative_to(ROOT).as_posix() for p in (ROOT / "robots_nash").rglob("*.py")}
    source |= {"robots_nash/mjcf/" + p.name for p in (ROOT / "mjcf").glob("*.py")}
    assert source - names == set(), "modules missing from the wheel (list them in pyproject.toml)"
    assert not [n for n in names if "__pycache__" in n or n.endswith((".nbi", ".nbc"))]


@pytest.mark.slow
def test_a_scene_loads_from_the_unpacked_wheel(wheel, tmp_path):
    zipfile.ZipFile(wheel).extractall(tmp_path)
    code = (
        "import robots_nash, robots_nash.mjcf, robots_nash.physics.scene as s\n"
        "from pathlib import Path\n"
        "assert Path(robots_nash.__file__).is_relative_to(Path(sys.argv[1])), robots_nash.__file__\n"
        "assert Path(robots_nash.mjcf.__file__).is_relative_to(Path(sys.argv[1])), robots_nash.mjcf.__file__\n"
        "info = s.build_scene(3, 2)\n"
        "print(info.model.nbody, info.model.nu)\n")
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    proc = subprocess.run([sys.executable, "-c", "import sys\n" + code, str(tmp_path)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    nbody, nu = map(int, proc.stdout.split())
    assert nu == 6 and nbody >= 4  # world + 3 robots (+ ghosts/targets bodies if any)
