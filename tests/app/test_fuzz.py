"""Property-based fuzzing of scenario files: every malformed or hostile document is refused
with the project's own :class:`~robots_nash.app.config.ScenarioError`, whose every line reads
``"<file>: <field.path>: expected ..."`` -- never another exception, never a hang, never a
large allocation.

The generators only produce documents that are invalid by construction (each mutation is
invalid on its own, whatever else the document holds), so "refused" is the oracle. Seeds
are fixed (``derandomize=True``, no example database): CI runs the same examples each
time. Examples per test are in ``EXAMPLES``; their sum is at least 1000. A smaller
sample goes through the real command line (``python -m robots_nash run``, subprocesses
in parallel): exit code 2, no traceback, the file named, no output directory.
"""
from __future__ import annotations

import concurrent.futures
import copy
import datetime
import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import tomli_w
from guards import HANG_S
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from robots_nash.app.config import (
    MAX_PROBLEMS,
    CommunicationConfig,
    CournotConfig,
    CoverageConfig,
    FaultsConfig,
    OutputConfig,
    PlantConfig,
    RingGraph,
    RuleConfig,
    Scenario,
    ScenarioError,
    SimulationConfig,
    load_setup,
    solver_tolerance,
)

ROOT = Path(__file__).resolve().parents[2]
SCEN = ROOT / "scenarios"

#: Examples per property test (sum >= 1000).
EXAMPLES = {"fields": 400, "structure": 200, "bytes": 150, "overrides": 100, "graphs": 100,
            "games": 50, "cross": 100}
assert sum(EXAMPLES.values()) >= 1000


def fuzz_settings(n: int, **kw):
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much], **kw)


def _load(name: str, **sim) -> dict:
    raw = tomllib.loads((SCEN / name).read_text())
    raw["simulation"].update({"plant": "ideal", **sim})
    return raw


BASES = {
    "paper": _load("cournot_paper.toml"),               # ring(5), preset Cournot, event, period 0.1
    "coverage": _load("coverage.toml"),                 # ring(8), planar coverage
    "grid": _load("coverage_grid_static.toml"),         # grid 2 x 3
    "random": _load("coverage_random_event.toml"),      # random(8, 0.4)
}
BASES["cournot"] = copy.deepcopy(BASES["paper"])        # the same game, every field explicit
BASES["cournot"]["game"] = {"kind": "cournot", "delta": [5.0, 8.0, 6.0, 9.0, 7.0],
                            "beta": [12.0, 15.0, 8.0, 11.0, 13.0], "gamma": [0.4, 0.5, 0.5, 0.3, 0.3],
                            "c": [25.0, 48.0, 15.0, 30.0, 45.0], "p": 10.0, "a": 0.001}


# ---- writing and the oracle --------------------------------------------------------------
@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


@pytest.mark.parametrize("name", sorted(BASES))
def test_the_bases_are_valid(fuzz_dir, name):
    """Mutations start from valid documents, so the mutation alone makes them invalid."""
    load_setup(write(fuzz_dir, BASES[name]))


def write(directory: Path, doc) -> Path:
    path = directory / "case.toml"
    path.write_bytes(doc if isinstance(doc, bytes) else tomli_w.dumps(doc).encode("utf-8"))
    return path


def assert_refused(path: Path, overrides=()) -> ScenarioError:
    """load_setup raises ScenarioError (nothing else) with "<file>: <field>: expected ..." lines."""
    with pytest.raises(ScenarioError) as info:
        load_setup(path, overrides)
    err = info.value
    assert err.source == str(path) and err.problems
    lines = str(err).splitlines()
    assert len(lines) <= MAX_PROBLEMS + 1
    for line in lines:
        assert line.startswith(f"{path}: "), line
        rest = line[len(f"{path}: "):]
        if rest.startswith("... and "):
            continue
        field, sep, _ = rest.partition(": expected ")
        assert sep and field.strip(), line
    return err


# ---- value strategies ---------------------------------------------------------------------
nonfinite = st.sampled_from([math.nan, math.inf, -math.inf])
texts = st.text(max_size=10)
tables = st.dictionaries(st.text(min_size=1, max_size=5), st.integers(), max_size=3)
dates = st.one_of(st.dates(), st.datetimes(), st.times())
not_a_number = st.one_of(texts, st.booleans(), tables, dates,
                         st.lists(texts, min_size=1, max_size=3), st.just([]))
not_an_int = st.one_of(not_a_number, st.floats(allow_nan=True))
not_a_string = st.one_of(st.integers(), st.floats(), st.booleans(), tables, dates,
                         st.lists(st.integers(), max_size=3))
not_a_bool = st.one_of(st.integers(), st.floats(), texts, tables, st.lists(st.booleans(), max_size=2))
not_a_table = st.one_of(st.integers(), st.floats(), texts, st.booleans(), dates,
                        st.lists(st.integers(), max_size=3))


#: Strings the schema refuses whatever their type check: too long (a 20,000-character name took
#: 26 s to draw as every figure title) or, for ``name``, holding a control character.
controls = st.one_of(st.characters(max_codepoint=0x1F), st.sampled_from(["\x7f", "\x85", "\x9b"]))
with_control = st.builds(lambda a, c, b: a + c + b, texts, controls, texts)


def too_long(limit: int):
    return st.builds(lambda c, k: c * k, st.characters(), st.integers(limit + 1, 20 * limit))


def finite(lo=None, hi=None):
    return st.floats(min_value=lo, max_value=hi, allow_nan=False, allow_infinity=False)


def below(x):  # strictly below x
    return finite(hi=x).filter(lambda v: v < x)


def above(x):  # strictly above x
    return finite(lo=x).filter(lambda v: v > x)


def ints_outside(lo=None, hi=None):
    parts = []
    if lo is not None:
        parts.append(st.integers(min_value=-2**63, max_value=lo - 1))
    if hi is not None:
        parts.append(st.integers(min_value=hi + 1, max_value=2**63 - 1))
    return st.one_of(*parts)


def bad_float(lo=None, hi=None, lo_open=False):
    """Values refused by a float field with bounds [lo, hi] (or (lo, hi] if lo_open)."""
    parts = [not_a_number, nonfinite]
    if lo is not None:
        parts.append(finite(hi=lo) if lo_open else below(lo))
    if hi is not None:
        parts.append(above(hi))
    return st.one_of(*parts)


def bad_int(lo=None, hi=None):
    return st.one_of(not_an_int, ints_outside(lo, hi))


def bad_enum(*allowed):
    return st.one_of(texts.filter(lambda t: t not in allowed), not_a_string)


def bad_numbers(lo=None, hi=1e6, lo_open=False, n=None):
    """Refused by a 'number or list of numbers' field (a list must have n entries)."""
    lo = -hi if lo is None else lo
    elem = bad_float(lo, hi, lo_open)
    parts = [elem, st.lists(elem, min_size=1, max_size=4),
             st.builds(lambda good, bad, k: good[:k] + [bad] + good[k:],
                       st.lists(finite(max(lo, -1e6) + 1, 1e6 - 1), min_size=0, max_size=5), elem,
                       st.integers(0, 5))]
    if n is not None:
        parts.append(st.lists(finite(max(lo, 0) + 1, 100), min_size=1, max_size=8)
                     .filter(lambda v: len(v) != n))
    return st.one_of(*parts)


def bad_points(n_points: int, dim: int = 2):
    """Refused by a list-of-points field that needs n_points points of dim coordinates."""
    pt = st.lists(finite(-5, 5), min_size=dim, max_size=dim)
    return st.one_of(
        not_a_string.filter(lambda v: not isinstance(v, list)), texts,
        st.lists(pt, min_size=0, max_size=12).filter(lambda v: len(v) != n_points),
        st.lists(st.lists(finite(-5, 5), min_size=0, max_size=6).filter(lambda p: len(p) != dim),
                 min_size=n_points, max_size=n_points),
        st.builds(lambda pts, bad, k: pts[:k] + [[bad, 0.0]] + pts[k + 1:],
                  st.lists(pt, min_size=n_points, max_size=n_points),
                  bad_float(-1e6, 1e6), st.integers(0, n_points - 1)),
        st.lists(st.lists(texts, min_size=dim, max_size=dim), min_size=1, max_size=n_points))


#: (base, dotted path) -> values that path refuses whatever the rest of the document holds.
FIELDS = {
    ("paper", "name"): st.one_of(not_a_string, too_long(200), with_control),
    ("paper", "description"): st.one_of(not_a_string, too_long(2000)),
    ("paper", "simulation.duration_s"): st.one_of(not_a_number, nonfinite, finite(hi=0.0), above(1e6)),
    ("paper", "simulation.dt_s"): bad_float(0.0, 1.0, lo_open=True),
    ("paper", "simulation.plant"): bad_enum("mujoco", "ideal"),
    ("paper", "simulation.seed"): bad_int(0),
    ("paper", "simulation.estimates0"): bad_enum("zeros", "true"),
    ("paper", "simulation.record_every"): bad_int(1, 10**8),
    ("paper", "simulation.estimate_frames"): bad_int(1, 100_000),
    ("paper", "rule.k"): bad_float(0.0, 1e6, lo_open=True),
    ("paper", "rule.alpha"): bad_float(0.0, 1e6, lo_open=True),
    ("paper", "rule.kink"): bad_enum("implicit", "explicit"),
    ("paper", "communication.scheme"): bad_enum("continuous", "periodic", "event", "static"),
    ("paper", "communication.period_s"): st.one_of(
        bad_float(0.0, 1e6, lo_open=True), st.integers(0, 10**6).map(lambda k: k * 0.01 + 0.005)),
    ("paper", "communication.b"): bad_float(0.0, 1e6, lo_open=True),
    ("paper", "communication.rho"): bad_float(0.0, 1e6, lo_open=True),
    ("paper", "communication.eta0"): bad_float(0.0, 1e6, lo_open=True),
    ("paper", "graph.kind"): bad_enum("ring", "path", "star", "complete", "grid", "random",
                                      "directed_ring", "explicit"),
    ("paper", "graph.n"): st.one_of(not_an_int, st.integers(-2**63, 4), st.integers(6, 2**63 - 1)),
    ("paper", "graph.weights"): st.one_of(
        bad_float(1e-6, 1e6), st.lists(finite(0.5, 2), min_size=3, max_size=5),
        st.tuples(finite(2.0, 5.0), finite(0.1, 1.9)).map(list)),
    ("paper", "graph.seed"): bad_int(0),
    ("paper", "game.kind"): bad_enum("cournot", "coverage"),
    ("paper", "game.preset"): bad_enum("paper"),
    ("paper", "game.delta"): bad_numbers(n=5),
    ("paper", "game.beta"): bad_numbers(lo=0.0, n=5),
    ("paper", "game.gamma"): bad_numbers(lo=0.0, n=5),
    ("paper", "game.c"): st.one_of(bad_numbers(n=5), finite(-10, 10)),
    ("paper", "game.p"): bad_float(-1e6, 1e6),
    ("paper", "game.a"): bad_float(0.0, 1e6),
    ("paper", "game.x0"): st.one_of(bad_numbers(n=5), finite(-10, 10)),
    ("coverage", "game.targets"): bad_points(8),
    ("coverage", "game.x0"): bad_points(8),
    ("coverage", "game.beta"): bad_numbers(lo=0.0, n=8),
    ("coverage", "game.gamma"): bad_numbers(lo=0.0, n=8),
    ("coverage", "game.kappa"): bad_float(0.0, 1e6),
    ("grid", "graph.rows"): st.one_of(not_an_int, st.integers(-2**63, 1), st.integers(3, 2**63 - 1)),
    ("grid", "graph.cols"): st.one_of(not_an_int, st.integers(-2**63, 2), st.integers(4, 2**63 - 1)),
    ("random", "graph.p"): st.one_of(bad_float(1e-3, 1.0), finite(0.0, 1e-16)),
    ("paper", "plant.scale"): bad_float(0.0, 1e3, lo_open=True),
    ("paper", "plant.offset"): st.one_of(bad_numbers(), st.lists(finite(-1, 1), min_size=2, max_size=4)),
    ("paper", "plant.integrator"): bad_enum("RK4", "Euler", "implicit", "implicitfast"),
    ("paper", "plant.ctrl_limit"): bad_float(0.0, 1e9, lo_open=True),
    ("paper", "plant.damping"): bad_float(0.0, 1e6),
    ("paper", "plant.friction"): bad_float(0.0, 1e6),
    ("paper", "plant.collisions"): not_a_bool,
    ("paper", "plant.robot_radius_m"): bad_float(1e-3, 10.0),
    ("paper", "plant.mass_kg"): bad_float(1e-3, 1e6),
    ("paper", "plant.rail_spacing_m"): bad_float(1e-3, 1e3),
    ("paper", "plant.arena_half_size_m"): bad_float(0.01, 80.0),
    ("paper", "output.video"): not_a_bool,
    ("paper", "output.gif"): not_a_bool,
    ("paper", "output.camera"): bad_enum("top", "persp"),
    ("paper", "output.fps"): bad_int(1, 240),
    ("paper", "output.speed"): bad_float(0.0, 1000.0, lo_open=True),
    # odd sizes are refused when a video is made (Setup.video_settings), not at load: files run with
    # --no-video are held to the types and bounds only (tests/acceptance/test_compat.py)
    ("paper", "output.width"): bad_int(16, 1920),
    ("paper", "output.height"): bad_int(16, 1080),
    ("paper", "output.layout"): bad_enum("panel", "scene", "view"),
    ("paper", "faults.loss"): st.one_of(bad_float(0.0, None), finite(1.0, 1e300)),
    ("paper", "faults.delay_steps"): st.one_of(
        not_an_int, st.integers(-2**63, -1), st.lists(st.integers(0, 5), min_size=3, max_size=4),
        st.tuples(st.integers(3, 9), st.integers(0, 2)).map(list), st.just([])),
    ("paper", "faults.quantum"): st.one_of(  # subnormal and tiny quanta fake a divergence
        bad_float(0.0, 1e6), st.floats(min_value=5e-324, max_value=9.9e-13, exclude_min=False),
        st.sampled_from([5e-324, 2.2250738585072014e-308, 1e-300])),
    ("paper", "faults.seed"): bad_int(0),
}
SCHEMA_FIELDS = sorted(FIELDS)


def set_path(doc: dict, path: str, value) -> dict:
    *parents, leaf = path.split(".")
    node = doc
    for part in parents:
        if not isinstance(node.get(part), dict):
            node[part] = {}
        node = node[part]
    node[leaf] = value
    return doc


@st.composite
def field_mutation(draw, base: str | None = None):
    keys = SCHEMA_FIELDS if base is None else [k for k in SCHEMA_FIELDS if k[0] == base]
    key = draw(st.sampled_from(keys))
    return key, draw(FIELDS[key])


@st.composite
def field_documents(draw):
    """One to three field values, each refused on its own, in one base document."""
    (base, path), value = draw(field_mutation())
    doc = copy.deepcopy(BASES[base])
    extra = draw(st.lists(field_mutation(base), max_size=2))
    for (_, p), v in extra + [((base, path), value)]:  # the first drawn is applied last
        set_path(doc, p, v)
    return doc


# ---- structural strategies ------------------------------------------------------------------
SECTION_MODELS = {"": Scenario, "simulation": SimulationConfig, "rule": RuleConfig,
                  "communication": CommunicationConfig, "graph": RingGraph, "game": CournotConfig,
                  "plant": PlantConfig, "output": OutputConfig, "faults": FaultsConfig}
REQUIRED = {"paper": ["simulation", "rule", "communication", "graph", "game",
                      "simulation.duration_s", "simulation.dt_s", "rule.k", "rule.alpha",
                      "communication.scheme", "graph.kind", "graph.n", "game.kind"],
            "cournot": ["game.c", "game.beta", "game.gamma", "game.p", "game.a"],
            "coverage": ["game.targets", "game.beta", "game.gamma", "game.kappa"]}


def delete_path(doc: dict, path: str) -> dict:
    *parents, leaf = path.split(".")
    node = doc
    for part in parents:
        node = node[part]
    del node[leaf]
    return doc


@st.composite
def unknown_key_documents(draw):
    doc = copy.deepcopy(BASES[draw(st.sampled_from(["paper", "coverage"]))])
    section = draw(st.sampled_from(sorted(SECTION_MODELS)))
    model = CoverageConfig if section == "game" and doc["game"]["kind"] == "coverage" else SECTION_MODELS[section]
    key = draw(st.text(min_size=1, max_size=12).filter(lambda k: k not in model.model_fields))
    value = draw(st.one_of(st.integers(), texts, st.booleans(), tables, st.lists(st.integers(), max_size=2)))
    node = doc if not section else doc.setdefault(section, {})
    node[key] = value
    return doc


@st.composite
def missing_key_documents(draw):
    base = draw(st.sampled_from(sorted(REQUIRED)))
    doc = copy.deepcopy(BASES[base])
    paths = draw(st.lists(st.sampled_from(REQUIRED[base]), min_size=1, max_size=3, unique=True))
    for p in sorted(paths, key=len):
        try:
            delete_path(doc, p)
        except KeyError:  # its section went first
            pass
    return doc


@st.composite
def wrong_table_documents(draw):
    """A string, number, list, date... where a table is expected."""
    doc = copy.deepcopy(BASES[draw(st.sampled_from(["paper", "coverage"]))])
    section = draw(st.sampled_from(["simulation", "rule", "communication", "graph", "game",
                                    "plant", "output", "faults"]))
    doc[section] = draw(not_a_table)
    return doc


def deep(depth: int, kind: str) -> str:
    if kind == "array":
        return "[" * depth + "1" + "]" * depth
    return "{ a = " * depth + "1" + " }" * depth


@st.composite
def deep_documents(draw):
    """A value nested 11 .. 3000 levels deep (array or inline table) somewhere."""
    base = draw(st.sampled_from(["paper", "coverage"]))
    text = tomli_w.dumps(BASES[base])
    value = deep(draw(st.integers(11, 3000)), draw(st.sampled_from(["array", "table"])))
    where = draw(st.sampled_from(["top", "[rule]", "[game]", "[simulation]"]))
    if where == "top":
        text = f"junk = {value}\n" + text
    else:
        text = text.replace(f"{where}\n", f"{where}\njunk = {value}\n", 1)
    return text.encode()


structure_documents = st.one_of(unknown_key_documents(), missing_key_documents(),
                                wrong_table_documents(), deep_documents())


# ---- raw bytes --------------------------------------------------------------------------------
BROKEN_TOML = ["x = ", "[simulation", 'k = "unterminated', "= 3", "a = [1, 2", "[[rule]]",
               "k = 1 2", "bad key = 1", "[game]", "a = 1\na = 2", "x = 1979-13-45", "\x00", "\x07",
               "v = 0x", "v = 1__0", "v = .5", 'v = """', "[]", "v = {a = 1,}"]


@st.composite
def byte_documents(draw):
    base = tomli_w.dumps(BASES[draw(st.sampled_from(["paper", "coverage"]))]).encode()
    kind = draw(st.sampled_from(["empty", "binary", "non-utf8", "broken", "bom-broken", "text"]))
    if kind == "empty":
        return draw(st.sampled_from([b"", b"\n", b"# nothing here\n", b"   \t\n"]))
    if kind == "binary":
        return draw(st.binary(max_size=300))
    if kind == "non-utf8":
        bad = draw(st.sampled_from([b"\xff", b"\xfe\xff", b"\xc3\x28", b"\xa0\xa1", b"\xed\xa0\x80",
                                    b"\xf8\x88\x80\x80\x80", b"\x80"]))
        k = draw(st.integers(0, len(base)))
        return base[:k] + bad + base[k:]
    if kind == "text":  # random text: at best valid TOML without the required tables
        return draw(st.text(max_size=200)).encode("utf-8")
    lines = base.split(b"\n")
    k = draw(st.integers(0, len(lines)))
    snippet = draw(st.sampled_from(BROKEN_TOML)).encode()
    out = b"\n".join(lines[:k] + [snippet] + lines[k:])
    return (b"\xef\xbb\xbf" + out) if kind == "bom-broken" else out


# ---- graphs -----------------------------------------------------------------------------------
@st.composite
def disconnected_edges(draw, n: int):
    """Edges on agents 0..n-1 with at least two components."""
    cut = draw(st.integers(1, n - 1))
    order = draw(st.permutations(range(n)))
    left, right = order[:cut], order[cut:]
    pairs = [(i, j) for side in (left, right) for i in side for j in side if i < j]
    return [list(e) for e in draw(st.lists(st.sampled_from(pairs), max_size=12))] if pairs else []


@st.composite
def graph_documents(draw):
    base = draw(st.sampled_from(["paper", "coverage"]))
    doc = copy.deepcopy(BASES[base])
    N = 5 if base == "paper" else 8
    kind = draw(st.sampled_from(["disconnected", "zero-row", "asymmetric", "self-loop", "range",
                                 "negative", "diagonal", "tiny", "non-square", "unbalanced",
                                 "random-p", "grid-size", "huge-n", "both", "neither", "duplicate"]))
    g: dict = {"kind": "explicit"}
    if kind == "disconnected":
        edges = draw(disconnected_edges(N))
        g.update(n=N, edges=edges) if edges else g.update(n=N, edges=[[0, 0]])
    elif kind in ("zero-row", "asymmetric", "negative", "diagonal", "tiny", "non-square"):
        A = [[0.0 if i == j else 1.0 for j in range(N)] for i in range(N)]
        i = draw(st.integers(0, N - 1))
        j = (i + draw(st.integers(1, N - 1))) % N  # j != i
        if kind == "zero-row":
            A[i] = [0.0] * N
            for r in A:
                r[i] = 0.0
        elif kind == "asymmetric":
            A[i][j] = draw(finite(1.5, 10))
        elif kind == "negative":
            A[i][j] = A[j][i] = draw(finite(-1e6, -1e-9))
        elif kind == "diagonal":
            A[i][i] = draw(finite(1e-3, 10))
        elif kind == "tiny":
            A[i][j] = A[j][i] = draw(finite(1e-300, 9e-7))
        else:
            A[i] = A[i] + [1.0]
        g.update(adjacency=A)
        if kind == "asymmetric" and draw(st.booleans()):  # nor a balanced digraph
            g["directed"] = True
            A[i][j], A[j][i] = 1.0, 0.0
    elif kind == "self-loop":
        g.update(n=N, edges=[[v, (v + 1) % N] for v in range(N)] + [[draw(st.integers(0, N - 1))] * 2])
    elif kind == "range":
        g.update(n=N, edges=[[v, (v + 1) % N] for v in range(N)]
                 + [[0, draw(st.one_of(st.integers(N, 2**63 - 1), st.integers(-2**63, -1)))]])
    elif kind == "unbalanced":  # a directed path is neither strongly connected nor balanced
        g.update(n=N, directed=True, edges=[[v, v + 1] for v in range(N - 1)])
    elif kind == "random-p":  # below the accepted 1e-3, or too small to give a connected sample
        g = {"kind": "random", "n": N, "p": draw(st.one_of(finite(0.0, 1e-16), finite(1e-300, 9e-4),
                                                           finite(1e-3, 0.004)))}
    elif kind == "grid-size":
        r = draw(st.integers(1, 300))
        c = draw(st.integers(1, 300).filter(lambda c: r * c != N))
        g = {"kind": "grid", "rows": r, "cols": c}
    elif kind == "huge-n":
        g = {"kind": draw(st.sampled_from(["ring", "path", "star", "complete", "random", "directed_ring"])),
             "n": draw(st.integers(201, 10**18))}
        if g["kind"] == "random":
            g["p"] = 0.5
    elif kind == "both":
        g.update(edges=[[0, 1]], adjacency=[[0.0, 1.0], [1.0, 0.0]])
    elif kind == "duplicate":  # an edge listed twice (undirected: also reversed) would overwrite its weight
        directed = draw(st.booleans())
        edges = [[v, (v + 1) % N] for v in range(N)] + ([[(v + 1) % N, v] for v in range(N)] if directed else [])
        i, j = draw(st.sampled_from(edges))
        again = [j, i] if not directed and draw(st.booleans()) else [i, j]
        edges.insert(draw(st.integers(0, len(edges))), again)
        g.update(n=N, directed=directed, edges=edges)
        if draw(st.booleans()):
            g["weights"] = draw(st.lists(finite(1.0, 10.0), min_size=len(edges), max_size=len(edges)))
    doc["graph"] = g
    return doc


# ---- games ------------------------------------------------------------------------------------
@st.composite
def game_documents(draw):
    kind = draw(st.sampled_from(["cournot-no-ne", "cournot-flat", "coverage-flat", "huge-n", "one-agent",
                                 "dim"]))
    if kind.startswith("cournot"):
        doc = copy.deepcopy(BASES["cournot"])
        g = doc["game"]
        g["a"], g["gamma"] = 0.0, 0.0
        if kind == "cournot-no-ne":  # linear cost beyond the kink, price above the pull: no NE
            g["beta"] = draw(st.lists(finite(0, 100), min_size=5, max_size=5))
            g["p"] = max(g["beta"]) + draw(finite(1e-3, 1e3))
        else:
            beta = draw(st.lists(finite(0, 100), min_size=5, max_size=5))
            beta[draw(st.integers(0, 4))] = 0.0
            g["beta"] = beta
        return doc
    doc = copy.deepcopy(BASES["coverage"])
    g = doc["game"]
    if kind == "coverage-flat":
        g["gamma"], g["kappa"] = 0.0, 0.0
        beta = draw(st.lists(finite(0, 2), min_size=8, max_size=8))
        beta[draw(st.integers(0, 7))] = 0.0
        g["beta"] = beta
    elif kind == "huge-n":
        N = draw(st.integers(201, 400))
        g["targets"] = [[float(i), 0.0] for i in range(N)]
        g.pop("x0")
        g["beta"] = g["gamma"] = 1.0
        doc["graph"] = {"kind": draw(st.sampled_from(["ring", "path", "complete"])), "n": N}
        doc["simulation"]["memory_gib"] = 1e-4  # sizes are limited by memory, not by a fixed N
    elif kind == "one-agent":
        g["targets"], g["beta"] = [[1.0, 2.0]], 1.0
        g.pop("x0")
        doc["graph"] = draw(st.sampled_from([{"kind": "explicit", "adjacency": [[0.0]]},
                                             {"kind": "explicit", "n": 1, "edges": [[0, 0]]}]))
    else:  # points of 4 .. 50 coordinates
        d = draw(st.integers(4, 50))
        g["targets"] = [[float(i)] * d for i in range(8)]
        g.pop("x0")
    return doc


# ---- cross-field ----------------------------------------------------------------------------
@st.composite
def cross_documents(draw):
    doc = copy.deepcopy(BASES[draw(st.sampled_from(["paper", "coverage"]))])
    sim, com = doc["simulation"], doc["communication"]
    kind = draw(st.sampled_from(["short", "steps", "period", "no-period", "mujoco-3d", "offset", "delay",
                                 "record", "mismatch"]))
    if kind == "short":
        sim["duration_s"] = draw(finite(1e-300, 0.0099))
    elif kind == "steps":
        sim["dt_s"] = draw(finite(1e-12, 1e-4))
        sim["duration_s"] = sim["dt_s"] * draw(finite(1.001e8, 1e12))
    elif kind == "period":
        com["period_s"] = draw(st.integers(0, 10**5)) * 0.01 + draw(st.sampled_from([0.003, 0.005, 0.0071]))
    elif kind == "no-period":
        com["scheme"] = "periodic"
        com.pop("period_s", None)
    elif kind == "mujoco-3d":
        sim["plant"] = "mujoco"
        doc["game"] = {"kind": "coverage", "targets": [[float(i), 0.0, 1.0] for i in range(doc["graph"]["n"])],
                       "beta": 0.5, "gamma": 1.0, "kappa": 1.0}
    elif kind == "offset":
        dim = 1 if doc["game"]["kind"] == "cournot" else 2
        doc.setdefault("plant", {})["offset"] = draw(st.lists(finite(-1, 1), min_size=1, max_size=5)
                                                     .filter(lambda v: len(v) != dim))
    elif kind == "delay":
        steps = round(sim["duration_s"] / sim["dt_s"])
        d = draw(st.integers(steps + 1, 2**62))
        doc["faults"] = {"delay_steps": draw(st.sampled_from([d, [0, d]]))}
    elif kind == "record":
        sim.update(dt_s=0.01, duration_s=1e6, record_every=draw(st.integers(1, 7)))
    else:
        N = doc["graph"]["n"]
        doc["graph"]["n"] = draw(st.integers(3, 200).filter(lambda n: n != N))
    return doc


# ---- the properties -----------------------------------------------------------------------------
@pytest.mark.slow
@fuzz_settings(EXAMPLES["fields"])
@given(doc=field_documents())
def test_hostile_field_values_are_refused(fuzz_dir, doc):
    assert_refused(write(fuzz_dir, doc))


@fuzz_settings(EXAMPLES["structure"])
@given(doc=structure_documents)
def test_unknown_missing_misplaced_and_deep_keys_are_refused(fuzz_dir, doc):
    assert_refused(write(fuzz_dir, doc))


@fuzz_settings(EXAMPLES["bytes"])
@given(data=byte_documents())
def test_empty_binary_non_utf8_and_broken_toml_are_refused(fuzz_dir, data):
    assert_refused(write(fuzz_dir, data))


def toml_value(v) -> str:
    """An inline TOML value (what a user would type after --set KEY=)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (datetime.date, datetime.time)):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(map(toml_value, v)) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"


@fuzz_settings(EXAMPLES["overrides"])
@given(mutations=st.lists(field_mutation("paper"), min_size=1, max_size=3))
def test_hostile_overrides_are_refused(mutations):
    overrides = [f"{path}={toml_value(value)}" for (_, path), value in mutations]
    err = assert_refused(SCEN / "cournot_paper.toml", overrides)
    paths = [path.split(".")[0] for (_, path), _ in mutations]
    assert any("(from --set)" in p or p.split(".")[0].split(":")[0] in paths for p in err.problems), \
        err.problems


@fuzz_settings(EXAMPLES["graphs"])
@given(doc=graph_documents())
def test_bad_and_disconnected_graphs_are_refused(fuzz_dir, doc):
    err = assert_refused(write(fuzz_dir, doc))
    assert any(p.startswith("graph") for p in err.problems), err.problems


@pytest.mark.slow
@fuzz_settings(EXAMPLES["games"])
@given(doc=game_documents())
def test_games_without_a_unique_equilibrium_are_refused(fuzz_dir, doc):
    err = assert_refused(write(fuzz_dir, doc))
    assert any(p.startswith(("game", "graph")) for p in err.problems), err.problems


@fuzz_settings(EXAMPLES["cross"])
@given(doc=cross_documents())
def test_cross_field_violations_are_refused(fuzz_dir, doc):
    assert_refused(write(fuzz_dir, doc))


# ---- in-range documents: accepted or refused, never a crash --------------------------------------
@st.composite
def in_range_documents(draw):
    """Every field drawn inside its range: validation may still refuse (disconnected random
    graph, no NE...), but only with a ScenarioError, and an accepted setup's theory works."""
    N = draw(st.integers(2, 12))
    coverage = draw(st.booleans())
    vals = st.one_of(finite(0, 1e6), st.lists(finite(0, 1e6), min_size=N, max_size=N))
    if coverage:
        dim = draw(st.integers(1, 3))
        pt = st.lists(finite(-1e6, 1e6), min_size=dim, max_size=dim)
        game = {"kind": "coverage", "targets": draw(st.lists(pt, min_size=N, max_size=N)),
                "beta": draw(vals), "gamma": draw(vals), "kappa": draw(finite(0, 1e6))}
    else:
        game = {"kind": "cournot", "c": draw(st.lists(finite(-1e6, 1e6), min_size=N, max_size=N)),
                "beta": draw(vals), "gamma": draw(vals), "p": draw(finite(-1e6, 1e6)),
                "a": draw(finite(0, 1e6)), "delta": draw(finite(-1e6, 1e6))}
    kind = draw(st.sampled_from(["ring", "path", "star", "complete", "random", "directed_ring"]
                                if N >= 3 else ["path", "star", "complete", "random", "directed_ring"]))
    graph = {"kind": kind, "n": N}
    if kind == "random":
        graph["p"] = draw(finite(0.05, 1.0).filter(lambda p: p > 0))
    if draw(st.booleans()):
        graph["weights"] = draw(finite(1e-6, 1e6))
    return {"simulation": {"duration_s": draw(finite(0.01, 1.0)), "dt_s": 0.01,
                           "seed": draw(st.integers(0, 2**63 - 1))},
            "rule": {"k": draw(finite(1e-9, 1e6).filter(lambda v: v > 0)),
                     "alpha": draw(finite(1e-9, 1e6).filter(lambda v: v > 0))},
            "communication": {"scheme": draw(st.sampled_from(["continuous", "periodic", "event", "static"])),
                              "period_s": 0.01 * draw(st.integers(1, 100))},
            "graph": graph, "game": game}


@pytest.mark.slow
@fuzz_settings(150)
@given(doc=in_range_documents())
def test_in_range_documents_load_or_are_refused_cleanly(fuzz_dir, doc):
    path = write(fuzz_dir, doc)
    try:
        setup = load_setup(path)
    except ScenarioError as exc:
        assert str(exc).startswith(f"{path}: ")
        return
    assert setup.nash.max_residual <= solver_tolerance(setup.game)
    report = setup.theory()
    for scheme in ("continuous", "periodic", "event", "static"):
        assert all(isinstance(w, str) for w in setup.theory_warnings(report, scheme=scheme))


def test_propose_gains_theorem4_with_tiny_theta():
    """Found by fuzzing: Theorem 4's alpha_min could be negative (sqrt of a negative)."""
    from robots_nash import graphs
    from robots_nash.model.theory import propose_gains, theorem4
    G = graphs.ring(3)
    p = propose_gains("4", theta=0.015625, w=0.015625, graph=G)
    assert p["alpha"] > 1 and theorem4(p["k"], p["alpha"], 0.015625, 0.015625, G).holds


# ---- through the real command line --------------------------------------------------------------
any_bad_document = st.one_of(field_documents(), structure_documents, byte_documents(),
                             graph_documents(), cross_documents())
CLI_CASES = 36


@settings(max_examples=1, deadline=None, derandomize=True, database=None,
          phases=[Phase.explicit, Phase.generate],
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                 HealthCheck.function_scoped_fixture])
@pytest.mark.slow
@given(docs=st.lists(any_bad_document, min_size=CLI_CASES, max_size=CLI_CASES))
def test_bad_files_through_the_cli_exit_2_and_write_nothing(tmp_path, docs):
    cases = []
    for i, doc in enumerate(docs):
        d = tmp_path / f"case{i}"
        d.mkdir()
        scen = d / f"bad_{i}.toml"
        scen.write_bytes(doc if isinstance(doc, bytes) else tomli_w.dumps(doc).encode())
        cases.append((d, scen))

    def run(case):
        d, scen = case
        return subprocess.run([sys.executable, "-m", "robots_nash", "run", str(scen), "--out", str(d / "out")],
                              cwd=d, capture_output=True, text=True, timeout=HANG_S)

    with concurrent.futures.ThreadPoolExecutor(max_workers=4) as pool:
        results = list(pool.map(run, cases))
    for (d, scen), res in zip(cases, results):
        assert res.returncode == 2, (scen.read_bytes()[:300], res.stderr)
        assert "Traceback" not in res.stderr, res.stderr
        assert f"{scen.name}: " in res.stderr, res.stderr
        assert not (d / "out").exists()
        assert sorted(p.name for p in d.iterdir()) == [scen.name]  # no runs/, no temp files
