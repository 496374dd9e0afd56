"""Scenario files: TOML declared, validated once up front, then turned into core objects.

A scenario has seven tables (``[simulation]``, ``[rule]``, ``[communication]``,
``[graph]``, ``[game]``, optional ``[plant]`` and ``[output]``); the schema is the set of
pydantic models below (``extra="forbid"`` everywhere, strict types: a quoted ``"15"`` is
not a number, ``true`` is not an integer, ``inf`` / ``nan`` are refused).

Validation happens in three passes, and every problem of a pass is reported at once in a
single :class:`ScenarioError` whose lines read ``"<file>: <field.path>: expected <...>,
got <...>"``:

1. the schema (types, ranges, unknown keys);
2. cross-field rules (``period_s`` a multiple of ``dt_s``, graph size = game size, ...);
3. building the core objects (:mod:`robots_nash.graphs`, :mod:`robots_nash.games`) and
   solving for the NE; their :class:`~robots_nash.errors.ParameterError` /
   :class:`~robots_nash.errors.AssumptionError` are re-reported against the field.

``--set KEY=VALUE`` overrides (:func:`apply_overrides`) edit the raw TOML dict *before*
validation, so they are checked exactly like the file.
"""
from __future__ import annotations

import copy
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import tomli_w
from pydantic import (BaseModel, BeforeValidator, ConfigDict, Field, ValidationError,
                      model_validator)
from pydantic_core import PydanticCustomError

from . import graphs
from .communication import Scheme, make_scheme
from .errors import AssumptionError, ParameterError, RobotsNashError
from .games import CournotGame, CoverageGame, Game
from .graphs import Graph
from .nash import NashResult, solve_nash
from .network import Faults
from .plant import IdealPlant, Plant
from .record import RunRecord
from .simulate import simulate
from .theory import Constants, TheoryReport, theory_report

#: Largest accepted number of agents. Memory of a run grows as ``estimate_frames * N^2 * n``.
MAX_AGENTS = 200

#: The paper's Section V Cournot game (``CournotGame.paper()``), used to fill ``preset = "paper"``.
PAPER_COURNOT = {"delta": [5.0, 8.0, 6.0, 9.0, 7.0], "beta": [12.0, 15.0, 8.0, 11.0, 13.0],
                 "gamma": [0.4, 0.5, 0.5, 0.3, 0.3], "c": [25.0, 48.0, 15.0, 30.0, 45.0],
                 "p": 10.0, "a": 0.001, "x0": [25.0, 30.0, 20.0, 30.0, 35.0]}


class ScenarioError(RobotsNashError, ValueError):
    """A scenario file (or a ``--set`` override) is invalid.

    Attributes
    ----------
    source : str
        The file name (or ``"<scenario>"`` for a dict).
    problems : list[str]
        One ``"<field.path>: expected <...>, got <...>"`` per problem.
    """

    def __init__(self, source: str, problems: Sequence[str]):
        self.source, self.problems = str(source), list(problems)
        super().__init__("\n".join(f"{self.source}: {p}" for p in self.problems))


# ---- number types -----------------------------------------------------------------------
def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _numbers(ge: float | None = None, gt: float | None = None, scalar: bool = True,
             min_len: int = 1):
    """A field type accepting a finite number and/or a list of finite numbers with a bound."""
    bound = f" > {gt:g}" if gt is not None else f" >= {ge:g}" if ge is not None else ""
    want = (f"a number{bound} or a list of numbers{bound}" if scalar
            else f"a list of at least {min_len} numbers{bound}")

    def ok(x: Any) -> bool:
        return (_is_number(x) and math.isfinite(x) and (gt is None or x > gt)
                and (ge is None or x >= ge))

    def check(v: Any):
        if scalar and ok(v):
            return float(v)
        if isinstance(v, list) and len(v) >= min_len and all(ok(x) for x in v):
            return [float(x) for x in v]
        raise PydanticCustomError("numbers", want)

    return Annotated[Any, BeforeValidator(check)]


NonNegNumbers = _numbers(ge=0.0)
Numbers = _numbers()
NumberList = _numbers(scalar=False)


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False,
                              validate_assignment=False)


# ---- [simulation], [rule], [communication] ---------------------------------------------------
class SimulationConfig(_Section):
    """``[simulation]``: horizon, step, plant and initial estimates."""

    duration_s: float = Field(gt=0, description="horizon (s)")
    dt_s: float = Field(gt=0, description="integration / communication step (s)")
    plant: Literal["mujoco", "ideal"] = "ideal"
    seed: int = Field(0, ge=0, description="seeds the theory constants and random graphs")
    estimates0: Literal["zeros", "true"] = "zeros"
    record_every: int = Field(1, ge=1, description="record positions every this many steps")
    estimate_frames: int = Field(200, ge=1, le=100_000, description="estimate snapshots kept")


class RuleConfig(_Section):
    """``[rule]``: gains of eq. ``csur`` / ``dsur``."""

    k: float = Field(gt=0, description="damping gain k (1/s)")
    alpha: float = Field(gt=0, description="consensus gain alpha (1/s)")
    kink: Literal["implicit", "explicit"] = Field(
        "implicit", description="subgradient selection at kinks (see robots_nash.rule)")


class CommunicationConfig(_Section):
    """``[communication]``: the scheme and its parameters."""

    scheme: Literal["continuous", "periodic", "event", "static"]
    period_s: float | None = Field(None, gt=0, description="Delta (s), a multiple of dt_s")
    b: float = Field(0.01, gt=0, description="decay rate of eta (eq. eta), 1/s")
    rho: float = Field(3.0, gt=0, description="weight of eta in eq. der")
    eta0: float = Field(1.0, gt=0, description="eta_i(0)")


# ---- [graph] ------------------------------------------------------------------------------
Agents = Annotated[int, Field(le=MAX_AGENTS)]
RangeWeights = _numbers(gt=0.0)


class _BuiltGraph(_Section):
    weights: RangeWeights | None = Field(
        None, description="all edges this weight, or [low, high]: uniform per edge (seeded)")
    seed: int | None = Field(None, ge=0, description="default: simulation.seed")


class RingGraph(_BuiltGraph):
    kind: Literal["ring"]
    n: Annotated[Agents, Field(ge=3)]


class PathGraph(_BuiltGraph):
    kind: Literal["path"]
    n: Annotated[Agents, Field(ge=2)]


class StarGraph(_BuiltGraph):
    kind: Literal["star"]
    n: Annotated[Agents, Field(ge=2)]


class CompleteGraph(_BuiltGraph):
    kind: Literal["complete"]
    n: Annotated[Agents, Field(ge=2)]


class GridGraph(_BuiltGraph):
    kind: Literal["grid"]
    rows: Annotated[Agents, Field(ge=1)]
    cols: Annotated[Agents, Field(ge=1)]


class RandomGraph(_BuiltGraph):
    kind: Literal["random"]
    n: Annotated[Agents, Field(ge=2)]
    p: float = Field(gt=0, le=1)


class DirectedRingGraph(_Section):
    kind: Literal["directed_ring"]
    n: Annotated[Agents, Field(ge=2)]
    weights: float | None = Field(None, gt=0)


class ExplicitGraph(_Section):
    kind: Literal["explicit"]
    n: Annotated[Agents, Field(ge=2)] | None = None
    edges: list[list[int]] | None = None
    adjacency: list[list[float]] | None = None
    weights: RangeWeights | None = Field(None, description="one weight or one per edge")
    directed: bool = False


GraphConfig = Annotated[RingGraph | PathGraph | StarGraph | CompleteGraph | GridGraph
                        | RandomGraph | DirectedRingGraph | ExplicitGraph,
                        Field(discriminator="kind")]
GRAPH_KINDS = {m.model_fields["kind"].annotation.__args__[0]: m
               for m in (RingGraph, PathGraph, StarGraph, CompleteGraph, GridGraph, RandomGraph,
                         DirectedRingGraph, ExplicitGraph)}


# ---- [game] -------------------------------------------------------------------------------
class CournotConfig(_Section):
    """``[game] kind = "cournot"``: the paper's cost, as printed (see :class:`CournotGame`).

    ``preset = "paper"`` fills every field not given from Section V.
    """

    kind: Literal["cournot"]
    preset: Literal["paper"] | None = None
    delta: Numbers | None = None
    beta: NonNegNumbers | None = None
    gamma: NonNegNumbers | None = None
    c: NumberList | None = None
    p: float | None = None
    a: float | None = Field(None, ge=0)
    x0: NumberList | None = None

    @model_validator(mode="after")
    def _fill(self) -> "CournotConfig":
        if self.preset == "paper":
            for key, value in PAPER_COURNOT.items():
                if getattr(self, key) is None:
                    setattr(self, key, copy.deepcopy(value))
        if self.delta is None and self.c is not None:
            self.delta = 0.0
        return self


class CoverageConfig(_Section):
    """``[game] kind = "coverage"``: planar coverage with cohesion (:class:`CoverageGame`)."""

    kind: Literal["coverage"]
    targets: list[list[float]] = Field(min_length=1)
    beta: NonNegNumbers
    gamma: NonNegNumbers
    kappa: float = Field(ge=0)
    x0: list[list[float]] | None = None


GameConfig = Annotated[CournotConfig | CoverageConfig, Field(discriminator="kind")]
GAME_KINDS = {"cournot": CournotConfig, "coverage": CoverageConfig}


# ---- [faults] -------------------------------------------------------------------------------
def _delay(v: Any):
    if isinstance(v, int) and not isinstance(v, bool) and v >= 0:
        return v
    if (isinstance(v, list) and len(v) == 2 and all(isinstance(d, int) and not isinstance(d, bool)
                                                    and d >= 0 for d in v) and v[0] <= v[1]):
        return list(v)
    raise PydanticCustomError("delay", "an integer >= 0 or a range [low, high] of them")


class FaultsConfig(_Section):
    """``[faults]``: communication faults (:class:`robots_nash.network.Faults`); absent = none."""

    loss: float = Field(0.0, ge=0, lt=1, description="per-link loss probability")
    delay_steps: Annotated[Any, BeforeValidator(_delay)] = Field(
        0, description="delivery delay in steps: fixed or [low, high]")
    quantum: float = Field(0.0, ge=0, description="broadcasts rounded to multiples of this")
    seed: int | None = Field(None, ge=0, description="default: simulation.seed")


# ---- [plant], [output] ----------------------------------------------------------------------
class PlantConfig(_Section):
    """``[plant]``: MuJoCo options (ignored by the ideal plant); see :func:`robots_nash.scene.build_scene`."""

    scale: float = Field(1.0, gt=0, description="metres per strategy unit")
    offset: Numbers | None = Field(None, description="metres, qpos = scale * x + offset")
    integrator: Literal["RK4", "Euler", "implicit", "implicitfast"] = "RK4"
    ctrl_limit: float | None = Field(None, gt=0, description="|u| cap, strategy units / s^2")
    damping: float = Field(0.0, ge=0, description="viscous joint damping (N s / m)")
    friction: float = Field(0.0, ge=0, description="joint friction loss (N)")
    collisions: bool = False
    robot_radius_m: float = Field(0.05, gt=0, le=10)
    mass_kg: float = Field(1.0, gt=0)
    rail_spacing_m: float = Field(0.3, gt=0, description="distance between rails (n = 1)")
    arena_half_size_m: float | None = Field(None, gt=0, description="default: fit the scene")


class OutputConfig(_Section):
    """``[output]``: video options for ``run`` (``video.mp4``, plus ``video.gif`` if ``gif``)."""

    video: bool = True
    gif: bool = Field(False, description="also write video.gif")
    camera: Literal["top", "persp"] = "top"
    fps: int = Field(30, ge=1, le=240)
    speed: float = Field(1.0, gt=0, description="playback speed-up (1 = real time)")
    width: int = Field(640, ge=16, le=1280)
    height: int = Field(480, ge=16, le=720)


class Scenario(_Section):
    """A whole scenario file."""

    name: str | None = None
    description: str = ""
    simulation: SimulationConfig
    rule: RuleConfig
    communication: CommunicationConfig
    graph: GraphConfig
    game: GameConfig
    plant: PlantConfig = PlantConfig()
    output: OutputConfig = OutputConfig()
    faults: FaultsConfig | None = None

    @model_validator(mode="after")
    def _defaults(self) -> "Scenario":
        if isinstance(self.graph, _BuiltGraph) and self.graph.seed is None:
            self.graph.seed = self.simulation.seed
        if self.faults is not None and self.faults.seed is None:
            self.faults.seed = self.simulation.seed
        return self

    def to_dict(self) -> dict:
        """The fully resolved scenario (defaults filled in) as plain JSON/TOML data."""
        return self.model_dump(mode="json", exclude_none=True)

    def to_toml(self) -> str:
        """:meth:`to_dict` as TOML text; loading it back gives an equal scenario."""
        return tomli_w.dumps(self.to_dict())


SECTIONS = {"simulation": SimulationConfig, "rule": RuleConfig,
            "communication": CommunicationConfig, "plant": PlantConfig, "output": OutputConfig,
            "faults": FaultsConfig}


# ---- overrides ---------------------------------------------------------------------------
def parse_override(text: str) -> tuple[tuple[str, ...], Any]:
    """``"a.b.c=VALUE"`` -> ``(("a", "b", "c"), value)``.

    ``VALUE`` is parsed as a TOML value (``0.5``, ``true``, ``[1, 2]``, ``"ring"``); anything
    that is not valid TOML is taken as a plain string (``scheme=periodic``).

    Raises
    ------
    ScenarioError
        No ``=``, or an empty key segment.
    """
    key, sep, value = text.partition("=")
    parts = tuple(p.strip() for p in key.split("."))
    if not sep or not all(parts):
        raise ScenarioError("--set", [f"{text}: expected KEY=VALUE with a dotted key such as "
                                      f"simulation.duration_s=1.0, got {text!r}"])
    value = value.strip()
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value
    return parts, parsed


def apply_overrides(raw: dict, overrides: Sequence[str], source: str = "<scenario>") -> dict:
    """A deep copy of ``raw`` with every ``KEY=VALUE`` of ``overrides`` set.

    Missing intermediate tables are created; setting *into* a value that is not a table
    is an error. Unknown keys are left for the schema to reject (``extra="forbid"``).
    """
    out = copy.deepcopy(raw)
    problems = []
    for text in overrides:
        parts, value = parse_override(text)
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
def _got(value: Any) -> str:
    if isinstance(value, str):
        return f"{value!r} (a string)"
    if isinstance(value, bool):
        return f"{str(value).lower()} (a boolean)"
    if isinstance(value, dict):
        return "a table" if not value else f"a table with keys {sorted(value)}"
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _model_at(loc: tuple, raw: dict) -> type[BaseModel] | None:
    """The model whose keys are allowed at ``loc`` (a section path), for 'unknown key' hints."""
    if len(loc) == 0:
        return Scenario
    if len(loc) == 1:
        sec = loc[0]
        if sec in SECTIONS:
            return SECTIONS[sec]
        table = raw.get(sec) if isinstance(raw.get(sec), dict) else {}
        kinds = GRAPH_KINDS if sec == "graph" else GAME_KINDS if sec == "game" else {}
        return kinds.get(table.get("kind"))
    return None


def _clean_loc(loc: tuple) -> tuple:
    """Drop the union tag pydantic inserts (``graph.ring.n`` -> ``graph.n``)."""
    if len(loc) >= 2 and loc[0] in ("graph", "game") and loc[1] in {**GRAPH_KINDS, **GAME_KINDS}:
        return (loc[0],) + tuple(loc[2:])
    return tuple(loc)


def _describe(err: dict, raw: dict, overridden: set[str]) -> str:
    loc = _clean_loc(err["loc"])
    path = ".".join(str(p) for p in loc) or "<top level>"
    kind, msg, value = err["type"], err["msg"], err.get("input")
    if kind == "missing":
        text = f"{path}: expected a value (this key is required), got nothing"
    elif kind == "extra_forbidden":
        model = _model_at(loc[:-1], raw)
        keys = sorted(model.model_fields, key=lambda f: f != "kind") if model else []
        allowed = f" (allowed: {', '.join(keys)})" if model else ""
        text = f"{path}: expected no such key{allowed}, got {_got(value)}"
    elif kind in ("union_tag_invalid", "union_tag_not_found"):
        tags = GRAPH_KINDS if loc and loc[0] == "graph" else GAME_KINDS
        got = _got(value.get("kind")) if isinstance(value, dict) and "kind" in value else "nothing"
        path += ".kind"
        text = f"{path}: expected one of {', '.join(map(repr, tags))}, got {got}"
    elif kind == "model_type":
        text = f"{path}: expected a table, got {_got(value)}"
    else:
        expected = msg[len("Input should be "):] if msg.startswith("Input should be ") else msg
        expected = (expected.replace("greater than or equal to", ">=").replace("greater than", ">")
                    .replace("less than or equal to", "<=").replace("less than", "<"))
        text = f"{path}: expected {expected}, got {_got(value)}"
    if any(path == o or path.startswith(o + ".") or o.startswith(path + ".") for o in overridden):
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
    data = apply_overrides(raw, overrides, source)
    overridden = {".".join(parse_override(o)[0]) for o in overrides}
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(source, [_describe(e, data, overridden) for e in exc.errors()]) from None
    problems = cross_check(scenario)
    if problems:
        raise ScenarioError(source, problems)
    return scenario


def load_scenario(path: str | Path, overrides: Sequence[str] = ()) -> Scenario:
    """Read and validate a TOML scenario file (see :func:`validate_scenario`)."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ScenarioError(str(path), [f"<file>: expected a readable TOML file, got {exc.strerror}"]) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(str(path), [f"<syntax>: expected valid TOML, got {exc}"]) from None
    return validate_scenario(raw, str(path), overrides)


# ---- cross-field rules ------------------------------------------------------------------------
def game_size(game: CournotConfig | CoverageConfig) -> int | None:
    """N declared by the ``[game]`` table (None when it cannot be told)."""
    if isinstance(game, CoverageConfig):
        return len(game.targets)
    return None if game.c is None else len(game.c) if isinstance(game.c, list) else 1


def graph_size(graph) -> int | None:
    """N declared by the ``[graph]`` table (None for an explicit graph without n / matrix)."""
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


def cross_check(s: Scenario) -> list[str]:
    """Rules spanning several fields; each problem as ``"path: expected ..., got ..."``."""
    out: list[str] = []
    sim, com = s.simulation, s.communication
    if sim.duration_s < sim.dt_s:
        out.append(f"simulation.duration_s: expected >= dt_s = {sim.dt_s:g}, got {sim.duration_s:g}")
    elif sim.duration_s / sim.dt_s > 1e8:
        out.append(f"simulation.duration_s: expected at most 1e8 steps of dt_s, got "
                   f"{sim.duration_s / sim.dt_s:.3g} steps")
    if com.period_s is not None:
        ratio = com.period_s / sim.dt_s
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio):
            out.append(f"communication.period_s: expected a positive integer multiple of "
                       f"simulation.dt_s = {sim.dt_s:g}, got {com.period_s:g}")
    elif com.scheme == "periodic":
        out.append("communication.period_s: expected a period (s) for scheme = 'periodic', got nothing")
    out += _check_game(s.game)
    out += _check_graph(s.graph)
    n_game, n_graph = game_size(s.game), graph_size(s.graph)
    if n_game is not None and n_graph is not None and n_game != n_graph:
        field = "graph.rows * graph.cols" if isinstance(s.graph, GridGraph) else "graph.n"
        out.append(f"{field}: expected {n_game} agents (the number of agents of [game]), got {n_graph}")
    dim = 1 if isinstance(s.game, CournotConfig) else len(s.game.targets[0]) if s.game.targets[0] else 0
    if sim.plant == "mujoco" and dim > 2:
        out.append(f"simulation.plant: expected 'ideal' for {dim}-dimensional strategies (the "
                   f"MuJoCo scene is 1-D or planar), got 'mujoco'")
    off = s.plant.offset
    if isinstance(off, list) and len(off) != dim:
        out.append(f"plant.offset: expected a number or {dim} numbers (one per strategy "
                   f"coordinate), got {len(off)}")
    if n_game is not None and n_game > MAX_AGENTS:
        out.append(f"game: expected at most {MAX_AGENTS} agents, got {n_game}")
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
        for key in ("delta", "beta", "gamma", "x0"):
            v = getattr(g, key)
            if isinstance(v, list) and len(v) != N:
                out.append(f"game.{key}: expected {'a number or ' if key != 'x0' else ''}{N} numbers "
                           f"(one per agent of game.c), got {len(v)}")
        if g.p is not None and not math.isfinite(g.p):
            out.append(f"game.p: expected a finite number, got {g.p}")
        return out
    dims = {len(t) for t in g.targets}
    if len(dims) != 1 or 0 in dims:
        out.append(f"game.targets: expected a list of [x, y] points of one common dimension, "
                   f"got points of lengths {sorted(dims)}")
        return out
    n = dims.pop()
    for key in ("beta", "gamma"):
        v = getattr(g, key)
        if isinstance(v, list) and len(v) != N:
            out.append(f"game.{key}: expected a number or {N} numbers (one per target), got {len(v)}")
    if g.x0 is not None and (len(g.x0) != N or any(len(p) != n for p in g.x0)):
        out.append(f"game.x0: expected {N} points of {n} coordinates (one per target), "
                   f"got {len(g.x0)} points")
    return out


def _check_graph(g) -> list[str]:
    out: list[str] = []
    if isinstance(g, _BuiltGraph) and isinstance(g.weights, list) and len(g.weights) != 2:
        out.append(f"graph.weights: expected one number or a range [low, high], got {g.weights}")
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
                       f"got {g.weights}")
        if any(len(row) != len(g.adjacency) for row in g.adjacency):
            out.append(f"graph.adjacency: expected a square N x N matrix, got rows of lengths "
                       f"{[len(r) for r in g.adjacency]}")
        elif g.n is not None and g.n != len(g.adjacency):
            out.append(f"graph.n: expected {len(g.adjacency)} (the size of graph.adjacency), got {g.n}")
        return out
    for m, e in enumerate(g.edges):
        if len(e) != 2 or not all(0 <= v < (n or 0) for v in e) or e[0] == e[1]:
            out.append(f"graph.edges.{m}: expected a pair [i, j] of distinct agents in 0..{(n or 1) - 1}, got {e}")
    if isinstance(g.weights, list) and len(g.weights) != len(g.edges):
        out.append(f"graph.weights: expected one number or {len(g.edges)} (one per edge), "
                   f"got {len(g.weights)}")
    if n is not None and n > MAX_AGENTS:
        out.append(f"graph.n: expected <= {MAX_AGENTS}, got {n}")
    return out


# ---- building the core objects -------------------------------------------------------------
def _param_path(section: str, name: str, renames: dict[str, str]) -> str:
    key = name.split(":")[-1].strip()
    return f"{section}.{renames.get(key, key)}"


def _core_problem(section: str, exc: Exception, renames: dict[str, str] | None = None) -> str:
    """A core ParameterError / AssumptionError re-phrased against the scenario field."""
    if isinstance(exc, ParameterError):
        return f"{_param_path(section, exc.name, renames or {})}: expected {exc.expected}, got {exc.got!r}"
    text = str(exc)
    label, _, rest = text.partition(" violated: ")
    if rest:
        return f"{section}: expected a graph satisfying {label}, got: {rest}"
    return f"{section}: expected a valid {section}, got: {text}"


def build_graph(g) -> Graph:
    """The :class:`~robots_nash.graphs.Graph` of a validated ``[graph]`` table."""
    weights = g.weights
    if isinstance(g, ExplicitGraph):
        n = graph_size(g)
        if g.adjacency is not None:
            return Graph(np.array(g.adjacency, dtype=float), directed=g.directed, name=f"explicit({n})")
        A = np.zeros((n, n))
        w = np.broadcast_to(np.asarray(1.0 if weights is None else weights, dtype=float), (len(g.edges),))
        for (i, j), wij in zip(g.edges, w):
            A[i, j] = wij
            if not g.directed:
                A[j, i] = wij
        return Graph(A, directed=g.directed, name=f"explicit({n})")
    if isinstance(g, DirectedRingGraph):
        return graphs.directed_ring(g.n, weights=weights)
    if isinstance(g, GridGraph):
        return graphs.grid(g.rows, g.cols, weights=weights, seed=g.seed)
    if isinstance(g, RandomGraph):
        return graphs.random_connected(g.n, g.p, seed=g.seed, weights=weights)
    builder = {"ring": graphs.ring, "path": graphs.path, "star": graphs.star,
               "complete": graphs.complete}[g.kind]
    return builder(g.n, weights=weights, seed=g.seed)


def build_game(g) -> Game:
    """The :class:`~robots_nash.games.Game` of a validated ``[game]`` table."""
    if isinstance(g, CournotConfig):
        return CournotGame(delta=g.delta, beta=g.beta, gamma=g.gamma, c=g.c, p=g.p, a=g.a, x0=g.x0)
    return CoverageGame(targets=g.targets, beta=g.beta, gamma=g.gamma, kappa=g.kappa, x0=g.x0)


#: The constants the paper states for its Cournot game (Section V).
PAPER_CONSTANTS = Constants(w=0.601, theta=1.001, theta_F=1.001, theta_augmented=1.001,
                            region_low=[], region_high=[], samples=0,
                            method="as stated in the paper (Section V), not estimated")


@dataclass
class Setup:
    """A validated scenario and the core objects built from it.

    Attributes
    ----------
    scenario : Scenario
    source : str
        File name, for messages.
    game, graph : the core objects.
    x0 : numpy.ndarray, shape (N, n)
        Initial strategies.
    nash : NashResult
        The NE and its residual certificate.
    """

    scenario: Scenario
    source: str
    game: Game
    graph: Graph
    x0: np.ndarray
    nash: NashResult

    @property
    def is_paper_game(self) -> bool:
        """True for the paper's Cournot costs (``preset = "paper"``, cost fields unchanged)."""
        g = self.scenario.game
        return (isinstance(g, CournotConfig) and g.preset == "paper"
                and all(np.allclose(getattr(g, k), PAPER_COURNOT[k]) for k in PAPER_COURNOT if k != "x0"))

    def make_scheme(self, name: str | None = None) -> Scheme:
        """A fresh scheme: the scenario's, or ``name`` with the scenario's parameters."""
        c = self.scenario.communication
        return make_scheme(name or c.scheme, period_s=c.period_s, b=c.b, rho=c.rho, eta0=c.eta0)

    def make_plant(self, kind: str | None = None) -> Plant:
        """A fresh plant: ``"ideal"`` or ``"mujoco"`` (default: the scenario's).

        The MuJoCo plant gets every ``[plant]`` option (see
        :func:`robots_nash.mujoco_plant.make_mujoco_plant`) and draws the NE ghosts and,
        for coverage, the targets. Raises :class:`ScenarioError` if the scene refuses them.
        """
        kind = kind or self.scenario.simulation.plant
        N, n = self.game.n_agents, self.game.dim
        if kind == "ideal":
            return IdealPlant(N, n)
        from .mujoco_plant import make_mujoco_plant  # lazy: MuJoCo only when asked for
        try:
            return make_mujoco_plant(N, n, self.scenario.plant, dt_s=self.scenario.simulation.dt_s,
                                     **self.scene_extras())
        except ParameterError as exc:
            raise ScenarioError(self.source, [_core_problem("plant", exc)]) from None

    def scene_extras(self) -> dict:
        """What the MuJoCo scene draws besides the robots: NE ghosts and coverage targets."""
        extras = {"ne_positions": self.nash.x}
        if isinstance(self.game, CoverageGame):
            extras["targets"] = self.game.targets
        return extras

    def run(self, *, scheme: str | Scheme | None = None, plant: str | Plant | None = None,
            duration_s: float | None = None, progress=None,
            raise_on_divergence: bool = True) -> RunRecord:
        """Simulate the scenario (optionally with another scheme / plant / horizon)."""
        sim, rule = self.scenario.simulation, self.scenario.rule
        scheme = scheme if isinstance(scheme, Scheme) else self.make_scheme(scheme)
        plant = plant if plant is not None and not isinstance(plant, str) else self.make_plant(plant)
        return simulate(self.game, self.graph, k=rule.k, alpha=rule.alpha, scheme=scheme,
                        duration_s=sim.duration_s if duration_s is None else duration_s,
                        dt_s=sim.dt_s, plant=plant, x0=self.x0, estimates0=sim.estimates0,
                        nash_equilibrium=self.nash.x, record_every=sim.record_every,
                        estimate_frames=sim.estimate_frames, progress=progress,
                        raise_on_divergence=raise_on_divergence, kink=rule.kink,
                        faults=self.faults())

    def faults(self) -> Faults | None:
        """The ``[faults]`` table as :class:`~robots_nash.network.Faults` (None when absent)."""
        f = self.scenario.faults
        if f is None:
            return None
        delay = tuple(f.delay_steps) if isinstance(f.delay_steps, list) else f.delay_steps
        return Faults(loss=f.loss, delay_steps=delay, quantum=f.quantum, seed=f.seed)

    def theory(self, constants: Constants | None = None) -> TheoryReport:
        """:func:`~robots_nash.theory.theory_report` with the scenario's k, alpha, period_s."""
        rule = self.scenario.rule
        return theory_report(self.game, self.graph, rule.k, rule.alpha,
                             period_s=self.scenario.communication.period_s,
                             nash_equilibrium=self.nash.x, constants=constants,
                             seed=self.scenario.simulation.seed)


def build_setup(scenario: Scenario, source: str = "<scenario>") -> Setup:
    """Build the game, the graph and the NE of a validated scenario.

    Raises
    ------
    ScenarioError
        A core object refused its parameters (named by field), or the NE solver failed.
    """
    problems: list[str] = []
    graph = game = None
    try:
        graph = build_graph(scenario.graph)
    except (ParameterError, AssumptionError) as exc:
        problems.append(_core_problem("graph", exc, {"n_agents": "n"}))
    try:
        game = build_game(scenario.game)
    except (ParameterError, AssumptionError) as exc:
        problems.append(_core_problem("game", exc, {"centers": "c" if scenario.game.kind == "cournot"
                                                    else "targets", "n_agents": "c"}))
    if problems:
        raise ScenarioError(source, problems)
    try:
        nash = solve_nash(game)
    except RobotsNashError as exc:
        raise ScenarioError(source, [f"game: expected a game with a unique NE (Assumption 2, "
                                     f"strongly monotone), got: {exc}"]) from None
    return Setup(scenario=scenario, source=source, game=game, graph=graph,
                 x0=game.default_x0(), nash=nash)


def load_setup(path: str | Path, overrides: Sequence[str] = ()) -> Setup:
    """:func:`load_scenario` then :func:`build_setup`: everything validated, nothing run."""
    return build_setup(load_scenario(path, overrides), str(path))
