"""Reading, overriding and validating scenario files (see :mod:`robots_nash.app.config`)."""
from __future__ import annotations

import copy
import math
import os
import re
import stat
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from ...model.fields import describe_value
from ...model.registry import PLANTS, ROBOTS
from .schema import (
    GAME_KINDS,
    GRAPH_KINDS,
    MAX_AGENTS,
    MAX_DEPTH,
    MAX_FILE_BYTES,
    MAX_STEPS,
    RECORD_BUDGET_BYTES,
    SECTIONS,
    SWITCHING_KINDS,
    LinkFailureConfig,
    Scenario,
    ScenarioError,
    SimulationConfig,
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
    if len(loc) != 1:
        return None
    if loc[0] in SECTIONS:
        return SECTIONS[loc[0]]
    table = raw.get(loc[0]) if isinstance(raw.get(loc[0]), dict) else {}
    return _KINDS.get(loc[0], {}).get(table.get("kind"))


#: The sections whose table is one of the registered kinds, with their ``{kind: config model}``.
_KINDS = {"graph": GRAPH_KINDS, "game": GAME_KINDS}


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


def _extra(err: dict, loc: tuple, path: str, raw: dict) -> tuple[str, str]:
    model = _model_at(loc[:-1], raw)
    keys = sorted(model.model_fields, key=lambda f: (f != "kind", f in _LATE_KEYS)) if model else []
    allowed = f" (allowed: {', '.join(keys)})" if model else ""
    return path, f"expected no such key{allowed}, got {describe_value(err.get('input'))}"


def _union_tag(err: dict, loc: tuple, path: str, raw: dict) -> tuple[str, str]:
    tags = SWITCHING_KINDS if loc[:2] == ("graph", "graphs") else _KINDS.get(loc[0] if loc else "", GAME_KINDS)
    value = err.get("input")
    got = describe_value(value.get("kind")) if isinstance(value, dict) and "kind" in value else "nothing"
    return path + ".kind", f"expected one of {', '.join(map(repr, tags))}, got {got}"


def _too_short(err: dict, loc: tuple, path: str, raw: dict) -> tuple[str, str]:
    if isinstance(err.get("input"), list) and not err["input"]:
        return path, "expected a non-empty list, got an empty list"
    return _generic(err, loc, path, raw)


def _generic(err: dict, loc: tuple, path: str, raw: dict) -> tuple[str, str]:
    msg = err["msg"]
    expected = msg[len("Input should be "):] if msg.startswith("Input should be ") else msg
    expected = (expected.replace("greater than or equal to", ">=").replace("greater than", ">")
                .replace("less than or equal to", "<=").replace("less than", "<"))
    got = (err.get("ctx") or {}).get("got")  # a custom error may say what is wrong itself
    return path, f"expected {expected}, got {got if got is not None else describe_value(err.get('input'))}"


def _table(err: dict, loc: tuple, path: str, raw: dict) -> tuple[str, str]:
    return path, f"expected a table, got {describe_value(err.get('input'))}"


#: pydantic's error types -> the formatter of their ``(path, "expected ..., got ...")``.
_FORMATS = {"missing": lambda err, loc, path, raw: (path, "expected a value (this key is required), got nothing"),
            "extra_forbidden": _extra, "union_tag_invalid": _union_tag, "union_tag_not_found": _union_tag,
            "too_short": _too_short, "model_type": _table, "model_attributes_type": _table, "dict_type": _table}


def _describe(err: dict, raw: dict, overridden: set[str]) -> str:
    loc = _clean_loc(err["loc"])
    path = ".".join(_key(p) for p in loc) or "<top level>"
    path, text = _FORMATS.get(err["type"], _generic)(err, loc, path, raw)
    return f"{path}: {text}" + (" (from --set)" if _touches(path, overridden) else "")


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
def game_size(game) -> int | None:
    """N declared by the ``[game]`` table (None when it cannot be told)."""
    return game.n_agents()


def graph_size(graph) -> int | None:
    """N declared by the ``[graph]`` table (None for an explicit graph without n / matrix, a proximity
    graph without n, or a switching schedule whose entries do not agree)."""
    return graph.size()


def strategy_dim(game) -> int:
    """n declared by the ``[game]`` table (0 when the targets have no coordinates)."""
    return game.strategy_dim()


def recorded_bytes(s: Scenario) -> int:
    """Memory of the recorded positions and velocities of a run (2 arrays of float64)."""
    sim = s.simulation
    n_steps = int(round(sim.duration_s / sim.dt_s))
    N = game_size(s.game) or 0
    return 2 * 8 * (n_steps // sim.record_every + 2) * N * max(1, strategy_dim(s.game))


def edges_estimate(graph, N: int) -> int:
    """Directed edges E (2 per undirected edge) the ``[graph]`` table will give, for the memory
    estimate (each kind's ``edges_estimate``): exact for ring, path, star, complete, grid, directed
    ring and explicit graphs, the expectation for random (p N (N - 1)) and geometric graphs
    (``pi r^2 N (N - 1)``, for uniform points; x0 / targets: the same formula), ``2 k N`` at most for
    knn; for a proximity graph the loop's first edge capacity (``8 N``: it grows when needed), for a
    switching schedule its largest entry."""
    return graph.edges_estimate(N)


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
    tracked = n + 1 if s.rule.estimator == "aggregate" else 0  # the aggregate estimator's m, at most n + 1
    E = edges_estimate(s.graph, N)
    faults = s.faults
    faulty = faults is not None and (faults.loss > 0 or faults.delay_steps != 0 or faults.quantum > 0)
    d = faults.delay_steps if faults is not None else 0
    robot = getattr(s.plant, "robot", None) or "point_mass"
    body = int(ROBOTS[robot].facts.get("recorded_floats", 0)) if robot in ROBOTS else 0  # a wheeled plant's rows
    fp = run_footprint(N, n, n_steps, n_edges=E, lazy=lazy, record_every=sim.record_every,
                       estimate_frames=sim.estimate_frames, faulty=faulty,
                       delay_hi=max(d) if isinstance(d, list) else int(d), tracked=tracked, body_floats=body)
    limit = int(sim.memory_gib * 2**30)
    if N <= 2000:  # a dense adjacency and Laplacian (robots_nash.model.graphs.DENSE_MAX_AGENTS)
        fp["network"] += 16 * N * N
        fp["total"] += 16 * N * N
    if fp["total"] <= limit:
        return []
    field, expected, _ = memory_advice(fp, limit, N, n, n_steps, lazy, True, tracked, body)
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
    sim = s.simulation
    steps = sim.duration_s / sim.dt_s
    if sim.duration_s < sim.dt_s:
        out.append(f"simulation.duration_s: expected >= dt_s = {sim.dt_s:g}, got {sim.duration_s:g}")
    elif steps > MAX_STEPS:
        out.append(f"simulation.duration_s: expected at most {MAX_STEPS:.0e} steps of dt_s, got "
                   f"{steps:.3g} steps")
    out += s.communication.problems(sim.dt_s)
    out += s.game.problems()
    out += s.graph.problems()
    n_game, n_graph = game_size(s.game), graph_size(s.graph)
    if n_game is not None and n_graph is not None and n_game != n_graph:
        out.append(f"graph.{s.graph.size_field()}: expected {n_game} agents (the number of agents of [game]), "
                   f"got {n_graph}")
    dim = strategy_dim(s.game)
    out += _check_changing(s, dim) + _check_plant(s, dim) + s.plant.problems(n_game, dim)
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


def _check_plant(s: Scenario, dim: int) -> list[str]:
    """The plant's limit on the strategy dimension (fact ``max_dim``) and ``plant.offset``'s length."""
    out, name = [], s.simulation.plant
    most = PLANTS[name].fact("max_dim")
    if most is not None and dim > most:
        fit = [e.name for e in PLANTS if e.fact("max_dim") is None or e.fact("max_dim") >= dim]
        out.append(f"simulation.plant: expected {' or '.join(map(repr, fit))} for {dim}-dimensional strategies "
                   f"({PLANTS[name].fact('max_dim_reason')}), got {name!r}")
    off = s.plant.offset
    if isinstance(off, list) and len(off) != dim:
        out.append(f"plant.offset: expected a number or {dim} numbers (one per strategy "
                   f"coordinate), got {len(off)}")
    return out


def changing_kind(graph) -> str | None:
    """What makes the edges of a ``[graph]`` table change during the run (a topology's kind, or
    ``"link_failure"``); None for a fixed graph."""
    return graph.changing()


def _check_changing(s: Scenario, dim: int) -> list[str]:
    """Rules of a graph that changes: planar games where the kind needs them, undirected graphs, the
    perfect network."""
    g, out = s.graph, []
    kind = changing_kind(g)
    if kind is None:
        return out
    if g.planar_reason is not None and dim != 2:
        what = "1-D strategies (a Cournot game: robots on rails of their own)" if dim == 1 else f"{dim}-D strategies"
        out.append(f"graph.kind: expected a planar game (2-D strategies: {g.planar_reason}) "
                   f"for kind = '{g.kind}', got {what}")
    if getattr(g, "link_failure", None) is not None and g.is_directed():
        flag = " with directed = true" if "directed" in type(g).model_fields else ""
        out.append(f"graph.link_failure: expected an undirected graph (a link fails in both directions at once), "
                   f"got kind = '{g.kind}'{flag}")
    f = s.faults
    delayed = f is not None and (max(f.delay_steps) if isinstance(f.delay_steps, list) else f.delay_steps) > 0
    if f is not None and (f.loss > 0 or delayed or f.quantum > 0):
        out.append(f"faults: expected no faults (loss = 0, delay_steps = 0, quantum = 0) with a graph that changes "
                   f"(graph: {kind}; only the perfect network is modelled there), got loss = {f.loss:g}, "
                   f"delay_steps = {f.delay_steps}, quantum = {f.quantum:g}")
    return out
