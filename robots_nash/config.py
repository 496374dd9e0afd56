"""Scenario files: TOML declared, validated once up front, then turned into core objects.

A scenario has five required tables (``[simulation]``, ``[rule]``, ``[communication]``,
``[graph]``, ``[game]``) and three optional ones (``[plant]``, ``[output]``, ``[faults]``),
plus optional top-level ``name`` and ``description`` strings; the schema is the set of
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

Hostile input
-------------
Validation is meant to refuse any document that the core could not run sanely, *before*
anything is allocated or simulated, always with a :class:`ScenarioError` (never another
exception). Besides types and ranges this means:

* the file: at most :data:`MAX_FILE_BYTES`, UTF-8 (a leading BOM is accepted), valid TOML,
  nested at most :data:`MAX_DEPTH` levels;
* sizes: ``2 <= N <= MAX_AGENTS`` agents, strategies of ``1 <= n <= MAX_DIM`` coordinates,
  at most ``1e8`` steps, and recorded positions / velocities (``2 x 8 bytes x N n`` per
  recorded step, see ``simulation.record_every``) within :data:`RECORD_BUDGET_BYTES`;
* magnitudes: game numbers, coordinates and offsets in ``[-MAX_ABS, MAX_ABS]``, gains and
  rates ``k, alpha, b, rho, eta0`` at most :data:`MAX_GAIN`, edge weights in
  ``[MIN_WEIGHT, MAX_WEIGHT]``, ``dt_s <= 1`` s;
* the graph: connected (Assumption 3) and numerically so (``lambda2 > 1e-12 lambda_max``);
* the game: an agent's cost must depend on its own strategy, and the NE solver must find an
  equilibrium. A game that is **not strongly monotone** (Assumption 2 fails, ``w <= 0``)
  but still has an equilibrium the solver certifies is *accepted*: the CLI then prints a
  warning (see :meth:`Setup.theory_warnings`) because uniqueness and the theorems'
  guarantees are lost, not the ability to run. Without an equilibrium it is an error
  naming ``game`` and the estimated ``w``. The solver first gets
  :data:`QUICK_SOLVER_ITERATIONS`; only a strongly monotone game with ``theta / w <=
  MAX_CONDITION`` gets its full budget after that, so a hopeless game fails in well under a
  second. The certificate asked for scales with the game (:func:`solver_tolerance`).
"""
from __future__ import annotations

import copy
import math
import reprlib
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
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
from .theory import Constants, TheoryReport, estimate_constants, theory_report

#: Largest accepted number of agents. Memory of a run grows as ``estimate_frames * N^2 * n``.
MAX_AGENTS = 200
#: Largest strategy dimension n (the theory's Jacobian is (N n) x (N n)).
MAX_DIM = 3
#: Bound on the magnitude of game numbers, coordinates and offsets (strategy units).
MAX_ABS = 1e6
#: Bound on the gains and rates k, alpha, b, rho, eta0 (keeps k^3 etc. far from overflow).
MAX_GAIN = 1e6
#: Accepted range of an edge weight a_ij > 0.
MIN_WEIGHT, MAX_WEIGHT = 1e-6, 1e6
#: Largest accepted number of integration steps duration_s / dt_s.
MAX_STEPS = 10**8
#: Memory the recorded positions and velocities may take (see ``simulation.record_every``).
RECORD_BUDGET_BYTES = 2**30
#: Largest scenario file read.
MAX_FILE_BYTES = 4 * 2**20
#: Deepest nesting of tables / arrays accepted in a scenario (the schema needs 4).
MAX_DEPTH = 10
#: At most this many problems are listed in one ScenarioError (the rest are counted).
MAX_PROBLEMS = 20
#: Iterations of the first NE solver attempt (well-posed games need tens to hundreds).
QUICK_SOLVER_ITERATIONS = 2000
#: Largest condition number theta / w given the solver's full budget after a failed first try.
MAX_CONDITION = 2000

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
        shown = self.problems[:MAX_PROBLEMS]
        if len(self.problems) > MAX_PROBLEMS:
            shown.append(f"... and {len(self.problems) - MAX_PROBLEMS} more problems")
        super().__init__("\n".join(f"{self.source}: {p}" for p in shown))


# ---- number types -----------------------------------------------------------------------
def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _numbers(ge: float | None = None, gt: float | None = None, le: float | None = MAX_ABS,
             scalar: bool = True, min_len: int = 1, text: str | None = None):
    """A field type accepting a finite number and/or a list of finite numbers with bounds.

    ``le`` bounds the value from above and, when no lower bound is given, ``-le`` from
    below (so the default is ``|x| <= MAX_ABS``). ``text`` replaces the bound's wording.
    """
    lo = ge if ge is not None else gt if gt is not None else (-le if le is not None else None)
    if text is None:
        if gt is not None:
            text = f"> {gt:g}" + (f" and <= {le:g}" if le is not None else "")
        elif ge is not None:
            text = f">= {ge:g}" + (f" and <= {le:g}" if le is not None else "")
        elif le is not None:
            text = f"in [{-le:g}, {le:g}]"
        else:
            text = ""
    bound = f" {text}" if text else ""
    want = (f"a number{bound} or a list of numbers{bound}" if scalar
            else f"a list of at least {min_len} numbers{bound}")

    def ok(x: Any) -> bool:
        return (_is_number(x) and math.isfinite(x) and (gt is None or x > gt)
                and (lo is None or x >= lo) and (le is None or x <= le))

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
#: One coordinate of a point (targets, x0): finite, |x| <= MAX_ABS.
Coord = Annotated[float, Field(ge=-MAX_ABS, le=MAX_ABS)]
Points = list[list[Coord]]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False,
                              validate_assignment=False)


# ---- [simulation], [rule], [communication] ---------------------------------------------------
class SimulationConfig(_Section):
    """``[simulation]``: horizon, step, plant and initial estimates."""

    duration_s: float = Field(gt=0, description="horizon (s), at most 1e8 steps of dt_s")
    dt_s: float = Field(gt=0, le=1.0, description="integration / communication step (s)")
    plant: Literal["mujoco", "ideal"] = "ideal"
    seed: int = Field(0, ge=0, description="seeds the theory constants and random graphs")
    estimates0: Literal["zeros", "true"] = "zeros"
    record_every: int = Field(1, ge=1, description="record positions / velocities every this "
                              "many steps (memory and trajectory.npz size: 16 N n bytes per record)")
    estimate_frames: int = Field(200, ge=1, le=100_000, description="estimate snapshots kept")


class RuleConfig(_Section):
    """``[rule]``: gains of eq. ``csur`` / ``dsur``."""

    k: float = Field(gt=0, le=MAX_GAIN, description="damping gain k (1/s)")
    alpha: float = Field(gt=0, le=MAX_GAIN, description="consensus gain alpha (1/s)")
    kink: Literal["implicit", "explicit"] = Field(
        "implicit", description="subgradient selection at kinks (see robots_nash.rule)")


class CommunicationConfig(_Section):
    """``[communication]``: the scheme and its parameters."""

    scheme: Literal["continuous", "periodic", "event", "static"]
    period_s: float | None = Field(None, gt=0, le=MAX_GAIN, description="Delta (s), a multiple of dt_s")
    b: float = Field(0.01, gt=0, le=MAX_GAIN, description="decay rate of eta (eq. eta), 1/s")
    rho: float = Field(3.0, gt=0, le=MAX_GAIN, description="weight of eta in eq. der")
    eta0: float = Field(1.0, gt=0, le=MAX_GAIN, description="eta_i(0)")


# ---- [graph] ------------------------------------------------------------------------------
Agents = Annotated[int, Field(le=MAX_AGENTS)]
RangeWeights = _numbers(gt=0.0, ge=MIN_WEIGHT, le=MAX_WEIGHT,
                        text=f"> 0 (in [{MIN_WEIGHT:g}, {MAX_WEIGHT:g}])")
Weight = Annotated[float, Field(ge=0, le=MAX_WEIGHT)]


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
    p: float = Field(ge=1e-3, le=1, description="edge probability (resampled until connected)")


class DirectedRingGraph(_Section):
    kind: Literal["directed_ring"]
    n: Annotated[Agents, Field(ge=2)]
    weights: float | None = Field(None, ge=MIN_WEIGHT, le=MAX_WEIGHT)


class ExplicitGraph(_Section):
    kind: Literal["explicit"]
    n: Annotated[Agents, Field(ge=2)] | None = None
    edges: list[list[int]] | None = None
    adjacency: list[list[Weight]] | None = None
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
    p: float | None = Field(None, ge=-MAX_ABS, le=MAX_ABS)
    a: float | None = Field(None, ge=0, le=MAX_ABS)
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
    targets: Points = Field(min_length=1)
    beta: NonNegNumbers
    gamma: NonNegNumbers
    kappa: float = Field(ge=0, le=MAX_ABS)
    x0: Points | None = None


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
    quantum: float = Field(0.0, ge=0, le=MAX_ABS, description="broadcasts rounded to multiples of this")
    seed: int | None = Field(None, ge=0, description="default: simulation.seed")


# ---- [plant], [output] ----------------------------------------------------------------------
class PlantConfig(_Section):
    """``[plant]``: MuJoCo options (ignored by the ideal plant); see :func:`robots_nash.scene.build_scene`."""

    scale: float = Field(1.0, gt=0, le=1e3, description="metres per strategy unit")
    offset: Numbers | None = Field(None, description="metres, qpos = scale * x + offset")
    integrator: Literal["RK4", "Euler", "implicit", "implicitfast"] = "RK4"
    ctrl_limit: float | None = Field(None, gt=0, le=1e9, description="|u| cap, strategy units / s^2")
    damping: float = Field(0.0, ge=0, le=1e6, description="viscous joint damping (N s / m)")
    friction: float = Field(0.0, ge=0, le=1e6, description="joint friction loss (N)")
    collisions: bool = False
    robot_radius_m: float = Field(0.05, ge=1e-3, le=10)
    mass_kg: float = Field(1.0, ge=1e-3, le=1e6)
    rail_spacing_m: float = Field(0.3, ge=1e-3, le=1e3, description="distance between rails (n = 1)")
    arena_half_size_m: float | None = Field(
        None, ge=0.01, le=80, description="half the visible height of camera 'top' (MuJoCo needs "
                                          "< 90 m); default: fit the scene")


class OutputConfig(_Section):
    """``[output]``: video options for ``run`` (``video.mp4``, plus ``video.gif`` if ``gif``)."""

    video: bool = True
    gif: bool = Field(False, description="also write video.gif")
    camera: Literal["top", "persp"] = "top"
    fps: int = Field(30, ge=1, le=240)
    speed: float = Field(1.0, gt=0, le=1000, description="playback speed-up (1 = real time)")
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
    except (tomllib.TOMLDecodeError, RecursionError):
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
_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict, _REPR.maxstring, _REPR.maxother = 3, 8, 6, 40, 40


def _got(value: Any) -> str:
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
    path = ".".join(_key(p) for p in loc) or "<top level>"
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
    elif kind in ("model_type", "model_attributes_type", "dict_type"):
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
    if not isinstance(raw, dict):
        raise ScenarioError(source, [f"<top level>: expected a table of sections, got {_got(raw)}"])
    deep = _depth_problem(raw)
    if deep:
        raise ScenarioError(source, [deep])
    data = apply_overrides(raw, overrides, source)
    deep = _depth_problem(data)
    if deep:
        raise ScenarioError(source, [deep + " (from --set)"])
    overridden = {".".join(parse_override(o)[0]) for o in overrides}
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(source, [_describe(e, data, overridden) for e in exc.errors()]) from None
    problems = cross_check(scenario)
    if problems:
        raise ScenarioError(source, problems)
    return scenario


def read_toml(path: str | Path) -> dict:
    """The raw TOML dict of a scenario file, or :class:`ScenarioError` naming the file.

    At most :data:`MAX_FILE_BYTES` are read (so ``/dev/zero`` or a huge file cannot exhaust
    memory); the text must be UTF-8 (a leading byte-order mark is accepted).
    """
    source = str(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise ScenarioError(source, [f"<file>: expected a readable TOML file, got {why}"]) from None
    except ValueError as exc:  # e.g. an embedded NUL in the path
        raise ScenarioError(source, [f"<file>: expected a readable TOML file, got {exc}"]) from None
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
        out.append(f"{field}: expected {n_game} agents (the number of agents of [game]), got {n_graph}")
    dim = strategy_dim(s.game)
    if sim.plant == "mujoco" and dim > 2:
        out.append(f"simulation.plant: expected 'ideal' for {dim}-dimensional strategies (the "
                   f"MuJoCo scene is 1-D or planar), got 'mujoco'")
    off = s.plant.offset
    if isinstance(off, list) and len(off) != dim:
        out.append(f"plant.offset: expected a number or {dim} numbers (one per strategy "
                   f"coordinate), got {len(off)}")
    if n_game is not None and n_game > MAX_AGENTS:
        out.append(f"game: expected at most {MAX_AGENTS} agents, got {n_game}")
    if s.faults is not None and steps <= MAX_STEPS:
        d = s.faults.delay_steps
        longest = max(d) if isinstance(d, list) else d
        if longest > round(steps):
            out.append(f"faults.delay_steps: expected at most the number of steps "
                       f"(duration_s / dt_s = {round(steps)}; a longer delay is a loss), got {d}")
    if not out and recorded_bytes(s) > RECORD_BUDGET_BYTES:
        per = recorded_bytes(s) / (round(steps) // sim.record_every + 2)
        need = math.ceil(round(steps) / max(1.0, RECORD_BUDGET_BYTES / per - 2))
        out.append(f"simulation.record_every: expected >= {need} so that the recorded positions "
                   f"and velocities fit in {RECORD_BUDGET_BYTES / 2**30:g} GiB ({round(steps)} "
                   f"steps, N = {n_game}, n = {dim}), got {sim.record_every} "
                   f"({recorded_bytes(s) / 2**30:.3g} GiB)")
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


def _check_graph(g) -> list[str]:
    out: list[str] = []
    if isinstance(g, _BuiltGraph) and isinstance(g.weights, list) and len(g.weights) != 2:
        out.append(f"graph.weights: expected one number or a range [low, high], got {_got(g.weights)}")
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
                       f"got {_got(g.weights)}")
        if len(g.adjacency) > MAX_AGENTS:
            return out + [f"graph.adjacency: expected at most {MAX_AGENTS} rows, got {len(g.adjacency)}"]
        if any(len(row) != len(g.adjacency) for row in g.adjacency):
            out.append(f"graph.adjacency: expected a square N x N matrix, got rows of lengths "
                       f"{_got([len(r) for r in g.adjacency])}")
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
    for m, e in enumerate(g.edges):
        if len(e) != 2 or not all(0 <= v < (n or 0) for v in e) or e[0] == e[1]:
            out.append(f"graph.edges.{m}: expected a pair [i, j] of distinct agents in 0..{(n or 1) - 1}, "
                       f"got {_got(e)}")
    if isinstance(g.weights, list) and len(g.weights) != len(g.edges):
        out.append(f"graph.weights: expected one number or {len(g.edges)} (one per edge), "
                   f"got {len(g.weights)}")
    return out


# ---- building the core objects -------------------------------------------------------------
def _param_path(section: str, name: str, renames: dict[str, str]) -> str:
    key = name.split(":")[-1].strip()
    return f"{section}.{renames.get(key, key)}"


def _core_problem(section: str, exc: Exception, renames: dict[str, str] | None = None) -> str:
    """A core ParameterError / AssumptionError re-phrased against the scenario field."""
    if isinstance(exc, ParameterError):
        return f"{_param_path(section, exc.name, renames or {})}: expected {exc.expected}, got {_got(exc.got)}"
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
    _estimated: Constants | None = field(default=None, repr=False, compare=False)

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
        try:
            from .mujoco_plant import make_mujoco_plant  # lazy: MuJoCo only when asked for
        except Exception as exc:  # a broken MUJOCO_GL makes `import mujoco` itself fail
            from .glbackend import backend_problem
            why = backend_problem() or f"{type(exc).__name__}: {exc}"
            raise ScenarioError(self.source, [
                f"simulation.plant: expected a MuJoCo that imports (or plant = \"ideal\"), got: "
                f"import mujoco failed ({why})"]) from None
        try:
            return make_mujoco_plant(N, n, self.scenario.plant, dt_s=self.scenario.simulation.dt_s,
                                     **self.scene_extras())
        except ParameterError as exc:
            raise ScenarioError(self.source, [_core_problem("plant", exc)]) from None
        except ValueError as exc:  # MuJoCo's compiler refused the scene
            text = " ".join(str(exc).split())
            hint = ("; the scene is too large for camera 'top' (visible height < 180 m): lower "
                    "plant.scale or set plant.arena_half_size_m" if "fovy" in text else "")
            raise ScenarioError(self.source, [f"plant: expected a scene MuJoCo can compile, got: "
                                              f"{text}{hint}"]) from None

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
        """:func:`~robots_nash.theory.theory_report` with the scenario's k, alpha, period_s.

        Without ``constants`` the estimated ``w``, ``theta`` are used (computed once per
        setup, on the default region around x(0), the kinks and the NE).
        """
        rule = self.scenario.rule
        if constants is None:
            if self._estimated is None:
                self._estimated = estimate_constants(self.game, nash_equilibrium=self.nash.x,
                                                     seed=self.scenario.simulation.seed)
            constants = self._estimated
        return theory_report(self.game, self.graph, rule.k, rule.alpha,
                             period_s=self.scenario.communication.period_s,
                             nash_equilibrium=self.nash.x, constants=constants,
                             seed=self.scenario.simulation.seed)

    def theorem_for(self, scheme: str | None = None) -> str | None:
        """The result that covers ``scheme`` (default: the scenario's) on this graph, or None.

        continuous -> Theorem 1 (Corollary 1 on a weight-balanced digraph), periodic ->
        Theorem 2, event -> Theorem 4; the static trigger and, on a digraph, the sampled
        schemes have none.
        """
        scheme = scheme or self.scenario.communication.scheme
        if self.graph.directed:
            return "Corollary 1" if scheme == "continuous" else None
        return {"continuous": "Theorem 1", "periodic": "Theorem 2", "event": "Theorem 4"}.get(scheme)

    def theory_warnings(self, report: TheoryReport | dict | None = None,
                        scheme: str | None = None) -> list[str]:
        """Why the theory does not guarantee convergence for ``scheme``; [] when it does.

        One message per failing item, each naming the conditions with both sides:

        * Assumption 2 when the estimated ``w <= 0`` (not strongly monotone on the region);
        * the theorem of ``scheme`` (see :meth:`theorem_for`) when any of its conditions
          fails, e.g. ``"Theorem 4 (sufficient) fails for scheme 'event': (4b) k > theta +
          sqrt(theta^2 + 2 alpha ||RL||): 4 vs 6.537; ..."``;
        * a sampled scheme on a digraph (no theorem covers it).

        The conditions are sufficient, not necessary: these are warnings, runs go ahead.
        """
        scheme = scheme or self.scenario.communication.scheme
        rep = (self.theory() if report is None else report)
        rep = rep.to_dict() if isinstance(rep, TheoryReport) else rep
        out = []
        c = rep["constants"]
        if not c["w"] > 0:
            out.append(f"Assumption 2 (strongly monotone pseudo-gradient) fails: w > 0: w = "
                       f"{c['w']:.4g} (estimated: {c['method']}); the NE found (certificate "
                       f"{self.nash.max_residual:.1e}) may not be unique and no theorem applies")
        name = self.theorem_for(scheme)
        if name is None:
            if self.graph.directed and scheme != "static":
                out.append(f"no theorem covers scheme '{scheme}' on a directed graph (Corollary 1 "
                           f"is for continuous communication)")
            return out
        check = next((t for t in rep["theorems"] if t["theorem"] == name), None)
        if check is None or check["holds"]:
            return out
        fails = [f"({d['label']}) {d['text']}: {_side(d['lhs'])} vs {_side(d['rhs'])}"
                 for d in check["conditions"] if not d["holds"]]
        if name == "Theorem 2" and self.scenario.communication.period_s is None:
            fails.append("(2e) tau > Delta: not checked (no communication.period_s)")
        out.append(f"{name} (sufficient) fails for scheme '{scheme}': " + "; ".join(fails))
        return out


def _side(v) -> str:
    """One side of a theorem condition: ``-inf`` is the undefined tau of Theorem 2."""
    if v is None or v == -math.inf:
        return "undefined (xi^2 <= 0)"
    return f"{v:.4g}"


def _graph_problems(graph: Graph) -> list[str]:
    """Numerical connectivity: lambda2 must stand clear of round-off in lambda_max."""
    if not graph.lambda2 > 1e-12 * max(graph.lambda_max, 1e-300):
        return [f"graph: expected a numerically connected graph (lambda2 > 1e-12 lambda_max), got "
                f"lambda2 = {graph.lambda2:.3g}, lambda_max = {graph.lambda_max:.3g}; the weights span "
                f"too many orders of magnitude"]
    return []


def _flat_agents(game: Game) -> tuple[list[int], str]:
    """Agents (1-based) whose cost does not depend on their own strategy, and why."""
    if isinstance(game, CournotGame):
        if game.a != 0:
            return [], ""
        flat = np.nonzero((game.gamma == 0) & (game.beta == 0))[0]
        return [int(i) + 1 for i in flat], ("beta_i = gamma_i = 0 and a = 0: J_i = delta_i - p x_i is "
                                            "linear in x_i (no best response, or all of R)")
    if isinstance(game, CoverageGame):
        if game.kappa != 0:
            return [], ""
        flat = np.nonzero((game.gamma == 0) & (game.beta == 0))[0]
        return [int(i) + 1 for i in flat], ("beta_i = gamma_i = 0 and kappa = 0: J_i = 0 for every "
                                            "x_i (every point is a best response)")
    return [], ""


def _no_ne_hint(game: Game) -> str:
    if isinstance(game, CournotGame) and game.a == 0:
        bad = np.nonzero((game.gamma == 0) & (game.beta < abs(game.p)))[0]
        if bad.size:
            return (f"; agents {[int(i) + 1 for i in bad]} have gamma_i = 0 and a = 0, so J_i is "
                    f"linear beyond its kink and needs beta_i >= |p| = {abs(game.p):g} to have a best "
                    f"response: make gamma_i or a positive")
    if isinstance(game, CoverageGame) and game.kappa == 0:
        return "; with kappa = 0 every agent needs gamma_i > 0 or beta_i > 0"
    return ""


def solver_tolerance(game: Game) -> float:
    """The NE certificate asked of :func:`~robots_nash.nash.solve_nash`: ``1e-12`` for
    games whose gradient terms are at most ~100 (every shipped scenario), relative
    ``1e-14`` of that scale above it (an absolute 1e-12 is below float resolution when
    the terms are ~1e12). The scale is the largest of ``beta_i`` and ``|F|`` at 0, x(0)
    and the kinks.
    """
    scale = max(1.0, float(np.max(game.beta, initial=0.0)))
    with np.errstate(all="ignore"):
        for x in (np.zeros_like(game.centers), game.default_x0(), game.centers):
            f = np.abs(game.smooth_pseudo_gradient(x))
            scale = max(scale, float(np.max(f, initial=0.0)) if np.all(np.isfinite(f)) else scale)
    return 1e-12 * max(1.0, scale / 100.0)


def _solve(game: Game, seed: int, source: str) -> NashResult:
    """The NE, or a ScenarioError naming ``game`` with the estimated ``w``.

    A first attempt gets :data:`QUICK_SOLVER_ITERATIONS`; if it fails, ``w`` is estimated
    and only a strongly monotone game (``w > 0``) gets the solver's full budget.
    """
    flat, why = _flat_agents(game)
    if flat:
        raise ScenarioError(source, [f"game: expected every agent's cost to depend on its own "
                                     f"strategy (Assumption 2), got agents {flat} (numbered 1..N) with {why}"])
    tol = solver_tolerance(game)
    with np.errstate(all="ignore"):
        try:
            return solve_nash(game, tol=tol, max_iter=QUICK_SOLVER_ITERATIONS)
        except RobotsNashError as exc:
            first = exc
        c = estimate_constants(game, samples=16, seed=seed)
        cond = c.theta / c.w if c.w > 0 and math.isfinite(c.w) else math.inf
        if cond <= MAX_CONDITION:
            try:
                return solve_nash(game, tol=tol)
            except RobotsNashError as exc:
                first = exc
    if not c.w > 0:
        mono = (f"a game that is not strongly monotone (estimated w = {c.w:.4g} <= 0 around x(0) "
                f"and the kinks)")
    elif cond > MAX_CONDITION:
        mono = (f"an ill-conditioned game (estimated theta / w = {c.theta:.4g} / {c.w:.4g} = "
                f"{cond:.3g} > {MAX_CONDITION:g}; the solver needs about 30 theta / w iterations)")
    else:
        mono = f"estimated w = {c.w:.4g}, theta = {c.theta:.4g}"
    raise ScenarioError(source, [f"game: expected a game with a Nash equilibrium (Assumption 2: a "
                                 f"strongly monotone pseudo-gradient, w > 0, makes it exist and "
                                 f"unique), got {mono} for which {first}{_no_ne_hint(game)}"])


def build_setup(scenario: Scenario, source: str = "<scenario>") -> Setup:
    """Build the game, the graph and the NE of a validated scenario.

    Raises
    ------
    ScenarioError
        A core object refused its parameters (named by field), the graph is numerically
        disconnected, an agent's cost ignores its own strategy, or no NE was found.
        A game that is merely not strongly monotone is accepted; see
        :meth:`Setup.theory_warnings`.
    """
    problems: list[str] = []
    graph = game = None
    try:
        graph = build_graph(scenario.graph)
        problems += _graph_problems(graph)
    except (ParameterError, AssumptionError) as exc:
        problems.append(_core_problem("graph", exc, {"n_agents": "n"}))
    try:
        game = build_game(scenario.game)
    except (ParameterError, AssumptionError) as exc:
        problems.append(_core_problem("game", exc, {"centers": "c" if scenario.game.kind == "cournot"
                                                    else "targets", "n_agents": "c"}))
    if problems:
        raise ScenarioError(source, problems)
    nash = _solve(game, scenario.simulation.seed, source)
    return Setup(scenario=scenario, source=source, game=game, graph=graph,
                 x0=game.default_x0(), nash=nash)


def load_setup(path: str | Path, overrides: Sequence[str] = ()) -> Setup:
    """:func:`load_scenario` then :func:`build_setup`: everything validated, nothing run."""
    return build_setup(load_scenario(path, overrides), str(path))
