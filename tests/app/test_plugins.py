"""``robots-nash --import MODULE``: a kind of the user's own, registered by a module the command imports first.

Each case runs the command in a fresh process (the registries start as shipped), in a directory holding
the user's module and scenario, and checks what the command says and writes against the same run made
through the Python API with the kind registered by hand.
"""
import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from guards import HANG_S

ROOT = Path(__file__).resolve().parents[2]
MODULE = '''
from robots_nash.model.communication import DynamicEvent
from robots_nash.model.registry import SCHEMES


@SCHEMES.register("every_third", theorem=None, params=("b", "rho", "eta0"), cycle=True)
class EveryThird(DynamicEvent):
    """eq. der checked at every third step only"""
    every = 3
'''
FAST = ["--set", "simulation.plant='ideal'", "--set", "simulation.duration_s=1.0",
        "--set", "communication.scheme='every_third'"]


def cli(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "robots_nash", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=HANG_S)


@pytest.fixture
def lab(tmp_path):
    (tmp_path / "every_third.py").write_text(MODULE)
    (tmp_path / "paper.toml").write_text((ROOT / "scenarios" / "cournot_paper.toml").read_text())
    return tmp_path


def test_without_the_import_the_scheme_is_refused_naming_the_field(lab):
    res = cli(lab, "show", "paper.toml", *FAST)
    assert res.returncode == 2
    assert "communication.scheme" in res.stderr and "every_third" in res.stderr


@pytest.mark.parametrize("where", ["before", "after"])
@pytest.mark.parametrize("spec", ["every_third", "every_third.py"])
def test_the_module_by_name_or_file_before_or_after_the_command(lab, spec, where):
    args = ["--import", spec, "show", "paper.toml", *FAST] if where == "before" else \
        ["show", "paper.toml", "--import", spec, *FAST]
    res = cli(lab, *args)
    assert res.returncode == 0, res.stderr
    assert 'scheme = "every_third"' in res.stdout


def test_a_run_with_the_users_scheme_is_the_run_python_makes_with_it(lab):
    res = cli(lab, "--import", "every_third.py", "run", "paper.toml", *FAST, "--no-video", "--out", "out")
    assert res.returncode == 0, res.stderr
    summary = json.loads((lab / "out" / "summary.json").read_text())
    sys.path.insert(0, str(lab))
    try:
        importlib.import_module("every_third")  # registers the scheme in this process

        from robots_nash.app.config import load_setup

        record = load_setup(lab / "paper.toml", [o for o in FAST if o != "--set"]).run()
    finally:
        sys.path.remove(str(lab))
        from robots_nash.model.registry import SCHEMES
        SCHEMES.unregister("every_third")
        sys.modules.pop("every_third", None)
    assert summary["broadcasts_total"] == int(record.events.agents.size)
    assert summary["broadcasts"] == record.events.counts().tolist()
    assert record.events.counts().sum() > 0


def test_compare_offers_the_users_scheme(lab):
    res = cli(lab, "--import", "every_third", "compare", "paper.toml", "--schemes", "every_third,periodic",
              "--set", "simulation.plant='ideal'", "--set", "simulation.duration_s=1.0", "--out", "cmp")
    assert res.returncode == 0, res.stderr
    assert "every_third" in (lab / "cmp" / "compare.json").read_text()


@pytest.mark.parametrize("spec, says", [
    ("nosuch", "--import: expected a module importable from {lab} or a .py file, got 'nosuch' "
               "(no module named 'nosuch')"),
    ("nosuch.py", "--import: expected a Python file (.py) or a module name, got 'nosuch.py' (no such file)"),
    ("paper.toml/", "--import: expected a Python file (.py) or a module name, got 'paper.toml/' (not a .py file)"),
    ("broken.py", "--import broken.py: importing it raised ValueError: homes must be 2-D (broken.py:2)"),
])
def test_a_module_that_cannot_be_imported_is_one_line_and_exit_2(lab, spec, says):
    (lab / "broken.py").write_text("import math\nraise ValueError('homes must be 2-D')\n")
    res = cli(lab, "--import", spec, "show", "paper.toml")
    assert res.returncode == 2
    line = res.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    assert line.startswith("error: ")
    assert says.format(lab=lab).replace("(broken.py:2)", "") in line
    if spec == "broken.py":
        assert line.endswith(f"({(lab / 'broken.py').resolve()}:2)")
