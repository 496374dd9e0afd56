"""Reading, overriding and validating scenario files (see :mod:`robots_nash.app.config`)."""
from __future__ import annotations

import copy
import math
import os
import re
import reprlib
import stat
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from .schema import (
    GAME_KINDS,
    GRAPH_KINDS,
    MAX_AGENTS,
    MAX_DEPTH,
    MAX_DIM,
    MAX_FILE_BYTES,
    MAX_STEPS,
    MIN_WEIGHT,
    RECORD_BUDGET_BYTES,
    SECTIONS,
    SWITCHING_KINDS,
    CournotConfig,
    CoverageConfig,
    ExplicitGraph,
    GridGraph,
    LinkFailureConfig,
    ProximityGraph,
    Scenario,
    ScenarioError,
    SimulationConfig,
    SwitchingGraph,
    _BuiltGraph,
)

__all__ = ["OverrideValueError", "apply_overrides", "changing_kind", "cross_check", "describe_value", "edges_estimate",
           "game_size", "graph_size", "load_scenario", "memory_problems", "overridden_paths", "parse_override",
           "read_toml", "recorded_bytes", "strategy_dim", "tag_overrides", "validate_scenario"]

# ---- overrides ---------------------------------------------------------------------------
def parse_override(text: str) -> tuple[tuple[str, ...], Any]:
    """``"a.b.c=VALUE"`` -> ``(("a", "b", "c"), value)``.

    ``VALUE`` is parsed as one TOML value (``0.5``, ``true``, ``[1, 2]``, ``"ring"``); a bare
    word that is not TOML is taken as a plain string (``scheme=periodic``). A key with quotes
    is a TOML dotted key (``'"rule.k"'`` is the one key ``rule.k``, not ``rule`` then ``k``).

    Raises
    ------
    ScenarioError
        No ``=``, or an empty key segment.
    OverrideValueError
        A value that holds more than one TOML value (a newline
        smuggling in another key or table), or text that is neither TOML nor a bare word (an
        unclosed quote or bracket: a broken string or list is not taken as text).
    """
    key, sep, value = text.partition("=")
    parts = _override_key(key)
    if not sep or not all(parts):
        raise ScenarioError("--set", [f"{text}: expected KEY=VALUE with a dotted key such as "
                                      f"simulation.duration_s=1.0, got {text!r}"])
    value = value.strip()
    where = ".".join(parts)
    try:
        doc = tomllib.loads(f"v = {value}")
    except (tomllib.TOMLDecodeError, RecursionError):
        if _MEANT_AS_TOML.search(value):
            raise OverrideValueError(f"{where}: expected a TOML value (a number, true / false, \"text\", "
                                     f"[a, list]) or a bare word, got {value!r}") from None
        return parts, value
    if list(doc) != ["v"]:  # a newline smuggled in more TOML (a key, a table)
        raise OverrideValueError(f"{where}: expected one TOML value, got {value!r} (it holds more TOML)")
    return parts, doc["v"]


class OverrideValueError(ValueError):
    """A ``--set`` value that is not one value; :func:`apply_overrides` reports it as a problem of the
    scenario's field, tagged ``(from --set)``, like every other problem an override causes."""


#: A ``--set`` value that is not TOML is taken as a plain string (``periodic``, ``My demo (v2)``) unless
#: it was meant as TOML and is broken: a quote anywhere, or an opening bracket or brace.
_MEANT_AS_TOML = re.compile(r"[\"']|^[\[{]")


def _override_key(key: str) -> tuple[str, ...]:
    """The segments of an override's key: split at dots, or parsed as a TOML key if quoted."""
    if ('"' in key or "'" in key) and not any(ch < " " for ch in key):
        try:
            node: Any = tomllib.loads(f"{key} = 0")
        except (tomllib.TOMLDecodeError, RecursionError):
            node = None
        parts: list[str] = []
        while isinstance(node, dict) and len(node) == 1:
            (part, node), = node.items()
            parts.append(part)
        if parts and node == 0 and not isinstance(node, (bool, dict)):  # one chain of keys: a dotted key
            return tuple(parts)
    return tuple(p.strip() for p in key.split("."))


def overridden_paths(overrides: Sequence[str]) -> set[str]:
    """The field paths set by ``overrides``, spelt as error messages spell them (quoted if needed)."""
    out = set()
    for text in overrides:
        try:
            parts, _ = parse_override(text)
        except OverrideValueError:
            parts = _override_key(text.partition("=")[0])
        out.add(".".join(_key(p) for p in parts))
    return out


def _touches(path: str, overridden: set[str]) -> bool:
    """Whether ``path`` is, contains or lies in an overridden field."""
    return any(path == o or path.startswith(o + ".") or o.startswith(path + ".") for o in overridden)


_DOTTED = re.compile(r"\[([a-z_]+)\]|(?<![\w.'])([a-z_][a-z0-9_]*(?:\.[a-z0-9_]+)+)(?![\w'])")
_BARE = re.compile(r"(?<![\w.'])([a-z]+_[a-z0-9_]+)(?![\w.'])")


def _mentioned_fields(problem: str) -> set[str]:
    """The field paths a cross-field problem names: its own, any ``a.b`` / ``[section]`` in the
    text, and bare field names (``dt_s``) of its section or of ``[simulation]``."""
    path, _, rest = problem.partition(": expected ")
    fields = {path.split(" ")[0]}
    fields.update(m.group(1) or m.group(2) for m in _DOTTED.finditer(problem))
    section = path.split(".")[0]
    model = SECTIONS.get(section)
    for word in _BARE.findall(rest):
        if model is not None and word in model.model_fields:
            fields.add(f"{section}.{word}")
        elif word in SimulationConfig.model_fields:
            fields.add(f"simulation.{word}")
    return fields


def tag_overrides(problems: Sequence[str], overrides: Sequence[str]) -> list[str]:
    """``problems`` (``"path: expected ..."``) with `` (from --set)`` appended to each one that
    involves a field set by ``overrides`` (for cross-field and later problems, which name
    several fields; see :func:`validate_scenario`)."""
    overridden = overridden_paths(overrides)
    if not overridden:
        return list(problems)
    return [p if p.endswith("(from --set)") or not any(_touches(f, overridden) for f in _mentioned_fields(p))
            else p + " (from --set)" for p in problems]


def apply_overrides(raw: dict, overrides: Sequence[str], source: str = "<scenario>") -> dict:
    """A deep copy of ``raw`` with every ``KEY=VALUE`` of ``overrides`` set.

    Missing intermediate tables are created; setting *into* a value that is not a table
    is an error. Unknown keys are left for the schema to reject (``extra="forbid"``).
    """
    out = copy.deepcopy(raw)
    problems = []
    for text in overrides:
        try:
            parts, value = parse_override(text)
        except OverrideValueError as exc:
            problems.append(f"{exc} (from --set)")
            continue
        node = out
        for depth, part in enumerate(parts[:-1]):
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                problems.append(f"{'.'.join(parts[:depth + 1])}: expected a table to set "
                                f"{'.'.join(parts)} in (--set), got {child!r}")
                break
            node = child
        else:
            node[parts[-1]] = value
    if problems:
        raise ScenarioError(source, problems)
    return out


# ---- error formatting ------------------------------------------------------------------------
_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict, _REPR.maxstring, _REPR.maxother = 3, 8, 6, 40, 40


def describe_value(value: Any) -> str:
    """A short description of an offending value (bounded in length and nesting)."""
    if isinstance(value, str):
        return f"{_REPR.repr(value)} (a string)"
    if isinstance(value, bool):
        return f"{str(value).lower()} (a boolean)"
    if isinstance(value, dict):
        if not value:
            return "a table"
        keys = sorted(map(str, value))
        shown = ", ".join(map(repr, keys[:8])) + (", ..." if len(keys) > 8 else "")
        return f"a table with keys [{shown}]"
    text = _REPR.repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _key(part: Any) -> str:
    """One segment of a field path; keys that are not plain words are quoted."""
    text = str(part)
    return text if text and text.replace("_", "").replace("-", "").isalnum() else repr(text)


def _depth_problem(raw: Any) -> str | None:
    """The path of the first value nested deeper than MAX_DEPTH (iterative: no recursion)."""
    stack = [(raw, ())]
    while stack:
        node, path = stack.pop()
        if len(path) > MAX_DEPTH:
            where = ".".join(_key(p) for p in path[:3])
            return (f"{where}: expected at most {MAX_DEPTH} levels of nested tables / arrays, "
                    f"got deeper nesting")
        if isinstance(node, dict):
            stack.extend((v, path + (k,)) for k, v in node.items())
        elif isinstance(node, list):
            stack.extend((v, path + (i,)) for i, v in enumerate(node))
    return None


def _model_at(loc: tuple, raw: dict) -> type[BaseModel] | None:
    """The model whose keys are allowed at ``loc`` (a section path), for 'unknown key' hints."""
    if len(loc) == 0:
        return Scenario
    if loc == ("graph", "link_failure"):
        return LinkFailureConfig
    if len(loc) == 3 and loc[:2] == ("graph", "graphs") and isinstance(loc[2], int):
        entries = raw.get("graph", {}).get("graphs") if isinstance(raw.get("graph"), dict) else None
        entry = entries[loc[2]] if isinstance(entries, list) and loc[2] < len(entries) else None
        return SWITCHING_KINDS.get(entry.get("kind")) if isinstance(entry, dict) else None
    if len(loc) == 1:
        sec = loc[0]
        if sec in SECTIONS:
            return SECTIONS[sec]
        table = raw.get(sec) if isinstance(raw.get(sec), dict) else {}
        kinds = GRAPH_KINDS if sec == "graph" else GAME_KINDS if sec == "game" else {}
        return kinds.get(table.get("kind"))
    return None


def _clean_loc(loc: tuple) -> tuple:
    """Drop the union tags pydantic inserts (``graph.ring.n`` -> ``graph.n``; in a switching schedule
    ``graph.switching.graphs.0.ring.n`` -> ``graph.graphs.0.n``)."""
    loc = tuple(loc)
    if len(loc) >= 2 and loc[0] in ("graph", "game") and loc[1] in {**GRAPH_KINDS, **GAME_KINDS}:
        loc = (loc[0],) + loc[2:]
    if len(loc) >= 4 and loc[:2] == ("graph", "graphs") and isinstance(loc[2], int) and loc[3] in SWITCHING_KINDS:
        loc = loc[:3] + loc[4:]
    return loc


#: Optional keys every fixed graph kind has, listed after the kind's own in 'no such key' hints.
_LATE_KEYS = ("link_failure", "union_window_s")


def _describe(err: dict, raw: dict, overridden: set[str]) -> str:
    loc = _clean_loc(err["loc"])
    path = ".".join(_key(p) for p in loc) or "<top level>"
    kind, msg, value = err["type"], err["msg"], err.get("input")
    if kind == "missing":
        text = f"{path}: expected a value (this key is required), got nothing"
    elif kind == "extra_forbidden":
        model = _model_at(loc[:-1], raw)
        keys = sorted(model.model_fields, key=lambda f: (f != "kind", f in _LATE_KEYS)) if model else []
        allowed = f" (allowed: {', '.join(keys)})" if model else ""
        text = f"{path}: expected no such key{allowed}, got {describe_value(value)}"
    elif kind in ("union_tag_invalid", "union_tag_not_found"):
        tags = (SWITCHING_KINDS if loc[:2] == ("graph", "graphs") else GRAPH_KINDS if loc and loc[0] == "graph"
                else GAME_KINDS)
        got = describe_value(value.get("kind")) if isinstance(value, dict) and "kind" in value else "nothing"
        path += ".kind"
        text = f"{path}: expected one of {', '.join(map(repr, tags))}, got {got}"
    elif kind == "too_short" and isinstance(value, list) and not value:
        text = f"{path}: expected a non-empty list, got an empty list"
    elif kind in ("model_type", "model_attributes_type", "dict_type"):
        text = f"{path}: expected a table, got {describe_value(value)}"
    else:
        expected = msg[len("Input should be "):] if msg.startswith("Input should be ") else msg
        expected = (expected.replace("greater than or equal to", ">=").replace("greater than", ">")
                    .replace("less than or equal to", "<=").replace("less than", "<"))
        got = (err.get("ctx") or {}).get("got")  # a custom error may say what is wrong itself
        text = f"{path}: expected {expected}, got {got if got is not None else describe_value(value)}"
    if _touches(path, overridden):
        text += " (from --set)"
    return text


def validate_scenario(raw: dict, source: str = "<scenario>",
                      overrides: Sequence[str] = ()) -> Scenario:
    """Validate a raw scenario dict (after ``overrides``) against the schema and cross-field rules.

    Raises
    ------
    ScenarioError
        Listing every problem found.
    """
    if not isinstance(raw, dict):
        raise ScenarioError(source, [f"<top level>: expected a table of sections, got {describe_value(raw)}"])
    deep = _depth_problem(raw)
    if deep:
        raise ScenarioError(source, [deep])
    data = apply_overrides(raw, overrides, source)
    deep = _depth_problem(data)
    if deep:
        raise ScenarioError(source, [deep + " (from --set)"])
    overridden = overridden_paths(overrides)
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(source, [_describe(e, data, overridden) for e in exc.errors()]) from None
    problems = cross_check(scenario)
    if problems:
        raise ScenarioError(source, tag_overrides(problems, overrides))
    return scenario


#: Extra flags of the scenario file's open(): never block (a FIFO), never adopt a terminal.
_OPEN_FLAGS = getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_BINARY", 0)


def _not_regular(mode: int) -> str:
    """``""`` for a regular file, else what it is (``"a named pipe (FIFO)"``, ...)."""
    if stat.S_ISREG(mode):
        return ""
    kinds = [(stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a named pipe (FIFO)"),
             (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
             (stat.S_ISSOCK, "a socket")]
    return next((text for test, text in kinds if test(mode)), "not a regular file")


def read_toml(path: str | Path) -> dict:
    """The raw TOML dict of a scenario file, or :class:`ScenarioError` naming the file.

    Only a regular file is opened (a FIFO, a socket or a device such as ``/dev/zero`` or a
    terminal is refused first: reading it could block or never end); at most
    :data:`MAX_FILE_BYTES` are read; the text must be UTF-8 (a leading byte-order mark is
    accepted).
    """
    source = str(path)
    try:
        not_regular = _not_regular(os.stat(path).st_mode)
        if not not_regular:  # O_NONBLOCK: should it become a FIFO after the stat, open() cannot block
            fd = os.open(path, os.O_RDONLY | _OPEN_FLAGS)
            with open(fd, "rb") as fh:
                not_regular = _not_regular(os.fstat(fd).st_mode)
                data = b"" if not_regular else fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise ScenarioError(source, [f"<file>: expected a readable TOML file, got {why}"]) from None
    except ValueError as exc:  # e.g. an embedded NUL in the path
        raise ScenarioError(source, [f"<file>: expected a readable TOML file, got {exc}"]) from None
    if not_regular == "a directory":
        raise ScenarioError(source, ["<file>: expected a readable TOML file, got a directory"])
    if not_regular:
        raise ScenarioError(source, [f"<file>: expected a scenario of at most {MAX_FILE_BYTES} bytes in a "
                                     f"regular file, got {not_regular} (not read: reading it could block "
                                     f"or never end)"])
    if len(data) > MAX_FILE_BYTES:
        raise ScenarioError(source, [f"<file>: expected a scenario of at most {MAX_FILE_BYTES} "
                                     f"bytes, got a larger file"])
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ScenarioError(source, [f"<file>: expected UTF-8 text, got byte 0x{data[exc.start]:02x} "
                                     f"at offset {exc.start}, which is not UTF-8"]) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(source, [f"<syntax>: expected valid TOML, got {exc}"]) from None
    except RecursionError:
        raise ScenarioError(source, [f"<syntax>: expected at most {MAX_DEPTH} levels of nested "
                                     f"tables / arrays, got far deeper nesting"]) from None


def load_scenario(path: str | Path, overrides: Sequence[str] = ()) -> Scenario:
    """Read and validate a TOML scenario file (see :func:`read_toml`, :func:`validate_scenario`)."""
    return validate_scenario(read_toml(path), str(path), overrides)


# ---- cross-field rules ------------------------------------------------------------------------
def game_size(game: CournotConfig | CoverageConfig) -> int | None:
    """N declared by the ``[game]`` table (None when it cannot be told)."""
    if isinstance(game, CoverageConfig):
        return len(game.targets)
    return None if game.c is None else len(game.c) if isinstance(game.c, list) else 1


def graph_size(graph) -> int | None:
    """N declared by the ``[graph]`` table (None for an explicit graph without n / matrix, a proximity
    graph without n, or a switching schedule whose entries do not agree)."""
    if isinstance(graph, SwitchingGraph):
        sizes = {graph_size(g) for g in graph.graphs} - {None}
        return sizes.pop() if len(sizes) == 1 else None
    if isinstance(graph, GridGraph):
        return graph.rows * graph.cols
    if isinstance(graph, ExplicitGraph):
        if graph.n is not None:
            return graph.n
        if graph.adjacency is not None:
            return len(graph.adjacency)
        if graph.edges:
            return 1 + max((max(e) for e in graph.edges if e), default=-1)
        return None
    return graph.n


def strategy_dim(game: CournotConfig | CoverageConfig) -> int:
    """n declared by the ``[game]`` table (0 when the targets have no coordinates)."""
    if isinstance(game, CournotConfig):
        return 1
    return len(game.targets[0])


def recorded_bytes(s: Scenario) -> int:
    """Memory of the recorded positions and velocities of a run (2 arrays of float64)."""
    sim = s.simulation
    n_steps = int(round(sim.duration_s / sim.dt_s))
    N = game_size(s.game) or 0
    return 2 * 8 * (n_steps // sim.record_every + 2) * N * max(1, strategy_dim(s.game))


def edges_estimate(graph, N: int) -> int:
    """Directed edges E (2 per undirected edge) the ``[graph]`` table will give, for the memory
    estimate: exact for ring, path, star, complete, grid, directed ring and explicit graphs,
    the expectation for random (p N (N - 1)) and geometric graphs (``pi r^2 N (N - 1)``, for
    uniform points; x0 / targets: the same formula), ``2 k N`` at most for knn; for a proximity graph
    the loop's first edge capacity (``8 N``: it grows when needed), for a switching schedule its largest
    entry."""
    if isinstance(graph, SwitchingGraph):
        return max(edges_estimate(g, N) for g in graph.graphs)
    if isinstance(graph, ProximityGraph):
        return min(8 * N, N * (N - 1))
    if isinstance(graph, GridGraph):
        r, c = graph.rows, graph.cols
        return 2 * (r * (c - 1) + c * (r - 1))
    if isinstance(graph, ExplicitGraph):
        if graph.edges is not None:
            return len(graph.edges) * (1 if graph.directed else 2)
        return sum(1 for row in graph.adjacency or [] for a in row if a > 0)
    kind = graph.kind
    if kind == "ring":
        return 2 * N
    if kind in ("path", "star"):
        return 2 * (N - 1)
    if kind == "directed_ring":
        return N
    if kind == "complete":
        return N * (N - 1)
    if kind == "random":
        return int(math.ceil(graph.p * N * (N - 1)))
    if kind == "geometric":
        return int(math.ceil(min(1.0, math.pi * graph.radius**2) * N * (N - 1)))
    if kind == "knn":
        return 2 * min(graph.k, N - 1) * N
    return N * (N - 1)


def memory_problems(s: Scenario) -> list[str]:
    """The run must fit in ``simulation.memory_gib``: estimate arrays, records, snapshots, network and
    event log as :func:`robots_nash.sim.simulation.run_footprint` counts them (built-in games are
    aggregative: the lazy store from ``LAZY_MIN_AGENTS`` agents on). The problem names the field
    that makes it fit, or the number of agents above which the estimate arrays cannot."""
    from ...sim.simulation import LAZY_MIN_AGENTS, memory_advice, run_footprint

    sim = s.simulation
    N, n = game_size(s.game), max(1, strategy_dim(s.game))
    if N is None:
        return []
    n_steps = int(round(sim.duration_s / sim.dt_s))
    lazy = N >= LAZY_MIN_AGENTS
    E = edges_estimate(s.graph, N)
    faults = s.faults
    faulty = faults is not None and (faults.loss > 0 or faults.delay_steps != 0 or faults.quantum > 0)
    d = faults.delay_steps if faults is not None else 0
    fp = run_footprint(N, n, n_steps, n_edges=E, lazy=lazy, record_every=sim.record_every,
                       estimate_frames=sim.estimate_frames, faulty=faulty,
                       delay_hi=max(d) if isinstance(d, list) else int(d))
    limit = int(sim.memory_gib * 2**30)
    if N <= 2000:  # a dense adjacency and Laplacian (robots_nash.model.graphs.DENSE_MAX_AGENTS)
        fp["network"] += 16 * N * N
        fp["total"] += 16 * N * N
    if fp["total"] <= limit:
        return []
    field, expected, _ = memory_advice(fp, limit, N, n, n_steps, lazy, True)
    where = {"estimate_frames": ("simulation.estimate_frames", sim.estimate_frames),
             "record_every": ("simulation.record_every", sim.record_every),
             "n_agents": ("game", f"{N} agents")}[field]
    expected = expected.replace("record_every", "simulation.record_every").replace(
        "estimate_frames", "simulation.estimate_frames")
    more = ("" if field != "n_agents" else
            f"; or raise simulation.memory_gib = {sim.memory_gib:g} (needs {fp['total'] / 2**30:.3g})")
    return [f"{where[0]}: expected {expected}{more}, got {where[1]}"]


def _size_problems(s: Scenario, steps: float, n_game: int | None, dim: int) -> list[str]:
    """The record budget (positions and velocities within :data:`RECORD_BUDGET_BYTES`) and the memory
    limit (:func:`memory_problems`), as one advice: when both ask for a larger ``record_every``, the
    problem shown is the one whose value satisfies both."""
    sim = s.simulation
    if recorded_bytes(s) <= RECORD_BUDGET_BYTES:
        return memory_problems(s)
    per = recorded_bytes(s) / (round(steps) // sim.record_every + 2)
    need = math.ceil(round(steps) / max(1.0, RECORD_BUDGET_BYTES / per - 2))
    budget = (f"simulation.record_every: expected >= {need} so that the recorded positions "
              f"and velocities fit in {RECORD_BUDGET_BYTES / 2**30:g} GiB ({round(steps)} "
              f"steps of duration_s / dt_s, N = {n_game}, n = {dim}), got {sim.record_every} "
              f"({recorded_bytes(s) / 2**30:.3g} GiB)")
    fixed = s.model_copy(update={"simulation": sim.model_copy(update={"record_every": need})})
    return memory_problems(s) if memory_problems(fixed) else [budget]


def cross_check(s: Scenario) -> list[str]:
    """Rules spanning several fields; each problem as ``"path: expected ..., got ..."``."""
    out: list[str] = []
    sim, com = s.simulation, s.communication
    steps = sim.duration_s / sim.dt_s
    if sim.duration_s < sim.dt_s:
        out.append(f"simulation.duration_s: expected >= dt_s = {sim.dt_s:g}, got {sim.duration_s:g}")
    elif steps > MAX_STEPS:
        out.append(f"simulation.duration_s: expected at most {MAX_STEPS:.0e} steps of dt_s, got "
                   f"{steps:.3g} steps")
    if com.period_s is not None:
        ratio = com.period_s / sim.dt_s
        if not (1 - 1e-6 <= ratio <= 1e12) or abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio):
            out.append(f"communication.period_s: expected a positive integer multiple of "
                       f"simulation.dt_s = {sim.dt_s:g}, got {com.period_s:g}")
    elif com.scheme == "periodic":
        out.append("communication.period_s: expected a period (s) for scheme = 'periodic', got nothing")
    out += _check_game(s.game)
    out += _check_graph(s.graph)
    n_game, n_graph = game_size(s.game), graph_size(s.graph)
    if n_game is not None and n_graph is not None and n_game != n_graph:
        field = "graph.rows * graph.cols" if isinstance(s.graph, GridGraph) else "graph.n"
        if isinstance(s.graph, SwitchingGraph):
            field = "graph.graphs.0." + ("rows * cols" if isinstance(s.graph.graphs[0], GridGraph) else "n")
        out.append(f"{field}: expected {n_game} agents (the number of agents of [game]), got {n_graph}")
    dim = strategy_dim(s.game)
    out += _check_changing(s, dim)
    if sim.plant == "mujoco" and dim > 2:
        out.append(f"simulation.plant: expected 'ideal' for {dim}-dimensional strategies (the "
                   f"MuJoCo scene is 1-D or planar), got 'mujoco'")
    off = s.plant.offset
    if isinstance(off, list) and len(off) != dim:
        out.append(f"plant.offset: expected a number or {dim} numbers (one per strategy "
                   f"coordinate), got {len(off)}")
    if n_game is not None and n_game > MAX_AGENTS:
        out.append(f"game: expected at most {MAX_AGENTS} agents, got {n_game}")
    out += s.safety.problems(dim) if s.safety is not None else []
    if s.faults is not None and steps <= MAX_STEPS:
        d = s.faults.delay_steps
        longest = max(d) if isinstance(d, list) else d
        if longest > round(steps):
            out.append(f"faults.delay_steps: expected at most the number of steps "
                       f"(duration_s / dt_s = {round(steps)}; a longer delay is a loss), got {d}")
    if not out:
        out += _size_problems(s, steps, n_game, dim)
    return out


def _check_game(g) -> list[str]:
    out: list[str] = []
    N = game_size(g)
    if isinstance(g, CournotConfig):
        for key in ("c", "beta", "gamma", "p", "a"):
            if getattr(g, key) is None:
                out.append(f"game.{key}: expected a value (required unless preset = 'paper'), got nothing")
        if N is None:
            return out
        if N < 2:
            out.append(f"game.c: expected at least 2 agents (one c_i per agent; consensus needs a "
                       f"connected graph of N >= 2), got {N}")
        for key in ("delta", "beta", "gamma", "x0"):
            v = getattr(g, key)
            if isinstance(v, list) and len(v) != N:
                out.append(f"game.{key}: expected {'a number or ' if key != 'x0' else ''}{N} numbers "
                           f"(one per agent of game.c), got {len(v)}")
        return out
    dims = {len(t) for t in g.targets}
    if len(dims) != 1 or 0 in dims:
        out.append(f"game.targets: expected a list of [x, y] points of one common dimension, "
                   f"got points of lengths {sorted(dims)[:10]}")
        return out
    n = dims.pop()
    if n > MAX_DIM:
        out.append(f"game.targets: expected points of at most {MAX_DIM} coordinates, got {n}")
    if N < 2:
        out.append(f"game.targets: expected at least 2 targets (one per agent; consensus needs a "
                   f"connected graph of N >= 2), got {N}")
    for key in ("beta", "gamma"):
        v = getattr(g, key)
        if isinstance(v, list) and len(v) != N:
            out.append(f"game.{key}: expected a number or {N} numbers (one per target), got {len(v)}")
    if g.x0 is not None and (len(g.x0) != N or any(len(p) != n for p in g.x0)):
        out.append(f"game.x0: expected {N} points of {n} coordinates (one per target), "
                   f"got {len(g.x0)} points")
    return out


def changing_kind(graph) -> str | None:
    """``"proximity"``, ``"switching"`` or ``"link_failure"`` for a ``[graph]`` table whose edges change
    during the run; None for a fixed graph."""
    if isinstance(graph, (ProximityGraph, SwitchingGraph)):
        return graph.kind
    return "link_failure" if getattr(graph, "link_failure", None) is not None else None


def _directed(g) -> bool:
    return g.kind == "directed_ring" or bool(getattr(g, "directed", False))


def _check_changing(s: Scenario, dim: int) -> list[str]:
    """Rules of a graph that changes: planar games for proximity, undirected graphs, the perfect network."""
    g, out = s.graph, []
    kind = changing_kind(g)
    if kind is None:
        return out
    if isinstance(g, ProximityGraph) and dim != 2:
        what = "1-D strategies (a Cournot game: robots on rails of their own)" if dim == 1 else f"{dim}-D strategies"
        out.append(f"graph.kind: expected a planar game (2-D strategies: radio range is a distance in the plane) "
                   f"for kind = 'proximity', got {what}")
    if kind == "link_failure" and _directed(g):
        out.append(f"graph.link_failure: expected an undirected graph (a link fails in both directions at once), "
                   f"got kind = '{g.kind}'" + (" with directed = true" if g.kind == "explicit" else ""))
    f = s.faults
    delayed = f is not None and (max(f.delay_steps) if isinstance(f.delay_steps, list) else f.delay_steps) > 0
    if f is not None and (f.loss > 0 or delayed or f.quantum > 0):
        out.append(f"faults: expected no faults (loss = 0, delay_steps = 0, quantum = 0) with a graph that changes "
                   f"(graph: {kind}; only the perfect network is modelled there), got loss = {f.loss:g}, "
                   f"delay_steps = {f.delay_steps}, quantum = {f.quantum:g}")
    return out


def _check_graph(g) -> list[str]:
    out: list[str] = []
    if isinstance(g, ProximityGraph):
        if g.drop_radius_m is not None and g.drop_radius_m < g.radius_m:
            out.append(f"graph.drop_radius_m: expected >= graph.radius_m = {g.radius_m:g} (links break beyond "
                       f"it: hysteresis), got {g.drop_radius_m:g}")
        return out
    if isinstance(g, SwitchingGraph):
        sizes = []
        for k, entry in enumerate(g.graphs):
            here = f"graph.graphs.{k}"
            out += [p.replace("graph.", here + ".").replace("graph:", here + ":") for p in _check_graph(entry)]
            if _directed(entry):
                out.append(f"{here}.kind: expected an undirected graph in a switching schedule, got "
                           f"'{entry.kind}'" + (" with directed = true" if entry.kind == "explicit" else ""))
            sizes.append(graph_size(entry))
        known = [(k, n) for k, n in enumerate(sizes) if n is not None]
        for k, n in known[1:]:
            if n != known[0][1]:
                out.append(f"graph.graphs.{k}: expected {known[0][1]} agents (as graph.graphs.{known[0][0]}), "
                           f"got {n}")
        return out
    if isinstance(g, _BuiltGraph) and isinstance(g.weights, list) and len(g.weights) != 2:
        out.append(f"graph.weights: expected one number or a range [low, high], got {describe_value(g.weights)}")
    if isinstance(g, _BuiltGraph) and isinstance(g.weights, list) and len(g.weights) == 2 \
            and g.weights[0] > g.weights[1]:
        out.append(f"graph.weights: expected [low, high] with low <= high, got {g.weights}")
    if isinstance(g, GridGraph) and g.rows * g.cols < 2:
        out.append(f"graph.rows * graph.cols: expected >= 2, got {g.rows * g.cols}")
    if isinstance(g, GridGraph) and g.rows * g.cols > MAX_AGENTS:
        out.append(f"graph.rows * graph.cols: expected <= {MAX_AGENTS}, got {g.rows * g.cols}")
    if not isinstance(g, ExplicitGraph):
        return out
    if (g.edges is None) == (g.adjacency is None):
        return out + ["graph: expected exactly one of 'edges' or 'adjacency' for kind = 'explicit', "
                      f"got {'both' if g.edges is not None else 'neither'}"]
    n = graph_size(g)
    if g.adjacency is not None:
        if g.weights is not None:
            out.append("graph.weights: expected no weights with 'adjacency' (the matrix holds them), "
                       f"got {describe_value(g.weights)}")
        if len(g.adjacency) > MAX_AGENTS:
            return out + [f"graph.adjacency: expected at most {MAX_AGENTS} rows, got {len(g.adjacency)}"]
        if any(len(row) != len(g.adjacency) for row in g.adjacency):
            out.append(f"graph.adjacency: expected a square N x N matrix, got rows of lengths "
                       f"{describe_value([len(r) for r in g.adjacency])}")
        elif g.n is not None and g.n != len(g.adjacency):
            out.append(f"graph.n: expected {len(g.adjacency)} (the size of graph.adjacency), got {g.n}")
        tiny = [(i, j) for i, row in enumerate(g.adjacency) for j, a in enumerate(row)
                if 0 < a < MIN_WEIGHT]
        if tiny:
            i, j = tiny[0]
            out.append(f"graph.adjacency.{i}.{j}: expected 0 (no edge) or a weight >= {MIN_WEIGHT:g}, "
                       f"got {g.adjacency[i][j]!r}")
        return out
    if not g.edges:
        return out + ["graph.edges: expected at least one pair [i, j], got an empty list"]
    if n is not None and n > MAX_AGENTS:
        return out + [f"graph.n: expected <= {MAX_AGENTS} (agents 0..{MAX_AGENTS - 1} in graph.edges), "
                      f"got {n}"]
    seen: dict[tuple[int, int], int] = {}
    for m, e in enumerate(g.edges):
        if len(e) != 2 or not all(0 <= v < (n or 0) for v in e) or e[0] == e[1]:
            out.append(f"graph.edges.{m}: expected a pair [i, j] of distinct agents in 0..{(n or 1) - 1}, "
                       f"got {describe_value(e)}")
            continue
        key = (e[0], e[1]) if g.directed else (min(e), max(e))
        if key in seen:  # a second weight for the same edge would silently replace the first
            first = seen[key]
            same = "the same edge" if g.directed else "the same undirected edge"
            out.append(f"graph.edges.{m}: expected each edge once (graph.edges.{first} = "
                       f"{list(g.edges[first])} is {same}), got {list(e)} again")
        else:
            seen[key] = m
    if isinstance(g.weights, list) and len(g.weights) != len(g.edges):
        out.append(f"graph.weights: expected one number or {len(g.edges)} (one per edge), "
                   f"got {len(g.weights)}")
    return out


