"""The documentation: the site builds strictly, the generated references cover the code, README's example runs.

The generators live in ``docs/hooks/reference.py`` (an MkDocs hook); the tests here walk the pydantic
schema, the registries and the argparse parser on their own and check that every table, field,
subcommand and option appears in what the generators write.
"""
import importlib.util
import re
import shutil
import signal
import subprocess
import sys
import typing
from pathlib import Path

import pytest
from guards import HANG_S
from pydantic import BaseModel

from robots_nash.app.cli import build_parser
from robots_nash.app.commands import common
from robots_nash.app.config import schema
from robots_nash.app.interrupts import STOP_SIGNALS
from robots_nash.model import registry

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"


def _hook():
    spec = importlib.util.spec_from_file_location("docs_reference_hook", ROOT / "docs" / "hooks" / "reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


HOOK = _hook()


def _sections(markdown: str, level: str = "## ") -> dict[str, str]:
    """``{heading: text up to the next heading of that level}``."""
    parts = re.split(rf"^{level}(.+)$", markdown, flags=re.M)
    return {parts[i].strip(): parts[i + 1] for i in range(1, len(parts), 2)}


def _models(annotation) -> list[type[BaseModel]]:
    """The pydantic models inside a field's type (Optional, Union, Annotated, list)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models(arg)]


# ---- the site ----------------------------------------------------------------------------------
@pytest.mark.slow
def test_mkdocs_build_strict_succeeds(tmp_path):
    pytest.importorskip("mkdocs")
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-f", str(ROOT / "mkdocs.yml"),
                           "-d", str(tmp_path / "site")], cwd=ROOT, capture_output=True, text=True, timeout=HANG_S)
    assert done.returncode == 0, done.stderr[-3000:]
    scenario = (tmp_path / "site" / "reference" / "scenario" / "index.html").read_text(encoding="utf-8")
    assert "duration_s" in scenario and "<!-- generated" not in scenario
    assert "Simulation" in (tmp_path / "site" / "reference" / "api" / "simulation" / "index.html").read_text()


def test_every_page_of_docs_is_in_the_nav():
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    pages = {p.relative_to(ROOT / "docs").as_posix() for p in (ROOT / "docs").rglob("*.md")} - {"scaling.md"}
    missing = {p for p in pages if p not in nav}
    assert not missing, missing


# ---- the scenario reference ----------------------------------------------------------------------
def test_the_scenario_reference_lists_every_field_of_every_table():
    page = _sections(HOOK.scenario_markdown())
    expected: dict[str, type[BaseModel]] = {}
    for name, info in schema.Scenario.model_fields.items():
        models = _models(info.annotation)
        if len(models) == 1:  # [graph] and [game] are unions of the registered kinds: below
            expected[f"`[{name}]`"] = models[0]
    for reg, table in ((registry.GRAPHS, "graph"), (registry.TOPOLOGIES, "graph"), (registry.GAMES, "game")):
        for kind, model in reg.configs().items():
            expected[f'`[{table}]` with `kind = "{kind}"`'] = model
    assert {"`[simulation]`", "`[rule]`", "`[communication]`", "`[plant]`", "`[output]`", "`[faults]`",
            "`[safety]`"} <= set(expected)
    assert len(expected) >= 7 + len(registry.GRAPHS) + len(registry.TOPOLOGIES) + len(registry.GAMES)
    for heading, model in expected.items():
        assert heading in page, f"no section {heading}"
        for field in model.model_fields:
            assert re.search(rf"^\| `{field}` \|", page[heading], re.M), f"{heading}: field {field} missing"
    top = page["Top level"]
    assert "| `name` |" in top and "| `description` |" in top


def test_the_scenario_reference_gives_type_default_bounds_and_units():
    sim = _sections(HOOK.scenario_markdown())["`[simulation]`"]
    row = next(line for line in sim.splitlines() if line.startswith("| `dt_s` |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1:5] == ["number", "required", "> 0, <= 1", "s"]
    assert cells[6].startswith("`dt_s = ")
    rule = _sections(HOOK.scenario_markdown())["`[communication]`"]
    row = next(line for line in rule.splitlines() if line.startswith("| `scheme` |"))
    for name in registry.SCHEMES.names():
        assert f'`"{name}"`' in row


def test_a_kind_registered_later_appears_in_the_references():
    from robots_nash.model.communication import DynamicEvent

    @registry.SCHEMES.register("docs_every_third", theorem=None, params=("b", "rho", "eta0"), cycle=False)
    class EveryThird(DynamicEvent):
        every = 3

    try:
        assert '`"docs_every_third"`' in HOOK.scenario_markdown()
        assert "`docs_every_third`" in HOOK.registries_markdown()
    finally:
        registry.SCHEMES.unregister("docs_every_third")
    assert "docs_every_third" not in HOOK.scenario_markdown()


# ---- the CLI reference and the exit codes ---------------------------------------------------------
def test_the_cli_reference_lists_every_subcommand_and_option():
    parser = build_parser()
    page = _sections(HOOK.cli_markdown())
    sub = next(a for a in parser._actions if a.dest == "command")
    assert len(sub.choices) >= 7
    for name, subparser in sub.choices.items():
        heading = f"`robots-nash {name}`"
        assert heading in page, heading
        for action in subparser._actions:
            for flag in action.option_strings:
                if flag not in ("-h", "--help"):
                    assert f"`{flag}`" in page[heading], f"{name}: {flag}"
    for action in parser._actions:
        for flag in action.option_strings:
            if flag not in ("-h", "--help"):
                assert f"`{flag}`" in page["`robots-nash`"], flag


def test_the_exit_codes_page_matches_the_code():
    text = (ROOT / "docs" / "reference" / "exit-codes.md").read_text(encoding="utf-8")
    rows = dict(re.findall(r"^\| (\d+) \| ([^|]+) \|", text, re.M))
    constants = {name: getattr(common, name) for name in dir(common) if name.startswith("EXIT_")}
    expected = {str(v): f"`{k}`" for k, v in constants.items()}
    expected |= {str(128 + s): signal.Signals(s).name for s in STOP_SIGNALS}
    assert {k: v.strip() for k, v in rows.items()} == expected
    cli = (ROOT / "robots_nash" / "app" / "cli.py").read_text(encoding="utf-8")
    assert "return 128 + signum" in cli  # the interrupt codes of the table


# ---- README ---------------------------------------------------------------------------------------
def test_readme_is_a_landing_page():
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 300
    assert 'pip install -e ".[test]" && python -m pytest -q' in text
    assert 'python -m pytest -q -m "not slow"' in text
    for phrase in ("this round", "previous stop", "used to", "this stop"):
        assert phrase not in text.lower(), phrase
    assert "(docs/tutorials/own-game.md)" in text


def test_readme_links_resolve():
    text = README.read_text(encoding="utf-8")
    links = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text)
    assert len(links) > 20
    for link in links:
        if not link.startswith("http"):
            assert (ROOT / link).exists(), link


def test_readme_python_example_runs(capsys):
    code = re.search(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S).group(1)
    assert len(code.strip().splitlines()) <= 12
    namespace: dict = {}
    exec(compile(code, "README.md example", "exec"), namespace)
    rec = namespace["rec"]
    assert rec.final_error < 1.0 and rec.events.counts().sum() > 0
    assert capsys.readouterr().out.strip()


@pytest.mark.skipif(shutil.which("git") is None, reason="git is needed to read the README's history")
def test_every_section_of_the_readme_before_the_docs_landed_somewhere():
    """Each heading of the 1,588-line README (a2da818's successor) is a page title or section of the docs."""
    old = subprocess.run(["git", "show", "cdd9777:README.md"], cwd=ROOT, capture_output=True, text=True)
    if old.returncode != 0:
        pytest.skip("the commit before the docs is not in this clone")
    docs = "\n".join(p.read_text(encoding="utf-8") for p in (ROOT / "docs").rglob("*.md"))
    titles = {t.strip().lower() for t in re.findall(r"^#+ (.+)$", docs, re.M)}
    headings = re.findall(r"^##+ (.+)$", old.stdout, re.M)
    assert len(headings) >= 20
    lost = [h for h in headings if not any(t.startswith(h.split(" (")[0].strip().lower()) for t in titles)]
    assert not lost, lost
