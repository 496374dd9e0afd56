"""The scenario schema: limits and pydantic models (see :mod:`robots_nash.app.config`)."""
from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from typing import Annotated, Any, Literal, Union

import tomli_w
from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

from ...errors import RobotsNashError

__all__ = ["Agents", "CommunicationConfig", "CompleteGraph", "Coord", "CournotConfig", "CoverageConfig",
           "DEFAULT_MEMORY_GIB", "DEFAULT_UNION_WINDOW_S", "Description", "DirectedRingGraph",
           "ExplicitGraph", "FIXED_GRAPHS", "FaultsConfig", "GAME_KINDS", "GRAPH_KINDS", "GameConfig",
           "GeometricGraph", "GraphConfig", "GridGraph", "KnnGraph", "LinkFailureConfig", "MAX_ABS", "MAX_AGENTS",
           "MAX_CONDITION", "MAX_DEPTH", "MAX_DESCRIPTION_CHARS", "MAX_DIM", "MAX_FILE_BYTES", "MAX_GAIN",
           "MAX_MEMORY_GIB", "MAX_NAME_CHARS", "MAX_PROBLEMS", "MAX_SEED", "MAX_STEPS", "MIN_QUANTUM", "Name",
           "NonNegNumbers", "NumberList", "Numbers", "OutputConfig", "PAPER_COURNOT", "PathGraph", "PlantConfig",
           "Points", "ProximityGraph", "QUICK_SOLVER_ITERATIONS", "RECORD_BUDGET_BYTES", "RandomGraph", "RangeWeights",
           "RingGraph", "RuleConfig", "SECTIONS", "SWITCHING_ENTRIES", "SWITCHING_KINDS", "SafetyConfig", "Scenario",
           "ScenarioError", "SimulationConfig", "StarGraph", "SwitchingEntry", "SwitchingGraph", "Weight"]


#: Largest N a scenario may declare: a bound on the integer only. Whether a run fits is decided
#: from what it would allocate (``simulation.memory_gib``, see ``robots_nash.sim.simulation.run_footprint``).
MAX_AGENTS = 1_000_000
#: Default and largest memory budget of a run (GiB), ``simulation.memory_gib``.
DEFAULT_MEMORY_GIB, MAX_MEMORY_GIB = 8.0, 4096.0
#: Largest strategy dimension n (the theory's Jacobian is (N n) x (N n)).
MAX_DIM = 3
#: Bound on the magnitude of game numbers, coordinates and offsets (strategy units).
MAX_ABS = 1e6
#: Bound on the gains and rates k, alpha, b, rho, eta0 (keeps k^3 etc. far from overflow).
MAX_GAIN = 1e6
#: Accepted range of an edge weight a_ij > 0.
MIN_WEIGHT, MAX_WEIGHT = 1e-6, 1e6
#: Largest seed (2**63 - 1): every seed reaches a 64-bit counter-based draw (faults, failing links) or
#: numpy's generator; a TOML integer is a signed 64-bit one.
MAX_SEED = 2**63 - 1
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
#: Longest accepted ``name`` (drawn as every figure title) and ``description``, in characters.
MAX_NAME_CHARS, MAX_DESCRIPTION_CHARS = 200, 2000
#: Smallest non-zero ``faults.quantum`` (below it rounding is meaningless, and subnormal quanta
#: turn every broadcast into inf / nan: a fake divergence).
MIN_QUANTUM = 1e-12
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


def _is_control(ch: str) -> bool:
    """C0 controls (NUL..US, including TAB, CR, LF, ESC), DEL and C1 controls (U+0080..U+009F)."""
    return ch < " " or "\x7f" <= ch <= "\x9f"


def _text(max_chars: int, single_line: bool):
    """A string field of at most ``max_chars`` characters; ``single_line``: no control characters.

    The error's ``got`` (``ctx["got"]``, see :func:`robots_nash.app.config.loading._describe`)
    says what is wrong: the length, or the first control character and its position.
    """
    want = f"a string of at most {max_chars} characters" + (
        " without control characters (no ESC, CR, LF, TAB or other C0 / C1 controls)" if single_line else "")

    def check(v: Any):
        if not isinstance(v, str):
            raise PydanticCustomError("text", want)
        if len(v) > max_chars:
            raise PydanticCustomError("text", want, {"got": f"a string of {len(v)} characters"})
        if single_line:
            bad = next((i for i, ch in enumerate(v) if _is_control(ch)), None)
            if bad is not None:
                raise PydanticCustomError("text", want, {"got": f"control character U+{ord(v[bad]):04X} "
                                                                f"at position {bad}"})
        return v

    return Annotated[Any, BeforeValidator(check)]


def _quantum(v: float) -> float:
    if 0 < v < MIN_QUANTUM:
        raise PydanticCustomError("quantum", f"0 (no rounding) or a quantum >= {MIN_QUANTUM:g}",
                                  {"got": repr(v)})
    return v


#: The top-level ``name`` (one line, used as figure and table titles) and ``description``.
Name = _text(MAX_NAME_CHARS, single_line=True)
Description = _text(MAX_DESCRIPTION_CHARS, single_line=False)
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
    seed: int = Field(0, ge=0, le=MAX_SEED, description="seeds the theory constants, random graphs, "
                      "failing links and faults")
    estimates0: Literal["zeros", "true"] = "zeros"
    record_every: int = Field(1, ge=1, le=MAX_STEPS, description="record positions / velocities every this "
                              "many steps (memory and trajectory.npz size: 16 N n bytes per record)")
    estimate_frames: int = Field(200, ge=0, le=100_000, description="estimate snapshots kept (0: none, "
                                 "only the final estimates)")
    memory_gib: float = Field(DEFAULT_MEMORY_GIB, gt=0, le=MAX_MEMORY_GIB, description="memory the run may "
                              "allocate (GiB): estimate arrays, records, network, event log")


class RuleConfig(_Section):
    """``[rule]``: gains of eq. ``csur`` / ``dsur``."""

    k: float = Field(gt=0, le=MAX_GAIN, description="damping gain k (1/s)")
    alpha: float = Field(gt=0, le=MAX_GAIN, description="consensus gain alpha (1/s)")
    kink: Literal["implicit", "explicit"] = Field(
        "implicit", description="subgradient selection at kinks (see robots_nash.model.rule)")
    estimate_deadzone: float = Field(0.0, ge=0, le=MAX_GAIN, description="epsilon (strategy units): "
                                     "agent i's estimates stand still while every entry of S_i C_i is "
                                     "below epsilon (0: eq. dsur)")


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


#: Default ``graph.union_window_s`` (s): the window of the union-connectivity report of a changing graph.
DEFAULT_UNION_WINDOW_S = 1.0


class LinkFailureConfig(_Section):
    """``[graph.link_failure]``: each edge of a fixed undirected graph fails and recovers as a seeded
    two-state Markov chain (:class:`robots_nash.model.topology.LinkFailure`); absent = links never fail."""

    mean_up_s: float = Field(gt=0, le=MAX_STEPS, description="mean time a link stays up (s)")
    mean_down_s: float = Field(gt=0, le=MAX_STEPS, description="mean time a link stays down (s)")
    seed: int | None = Field(None, ge=0, le=MAX_SEED, description="default: simulation.seed")


class _FixedGraph(_Section):
    """Fields every fixed kind has: optional failing links and the union window of their report."""

    link_failure: LinkFailureConfig | None = None
    union_window_s: float | None = Field(None, gt=0, le=MAX_STEPS, description="window (s) of the union-"
                                         f"connectivity report, failing links (default {DEFAULT_UNION_WINDOW_S:g})")


class _BuiltGraph(_FixedGraph):
    weights: RangeWeights | None = Field(
        None, description="all edges this weight, or [low, high]: uniform per edge (seeded)")
    seed: int | None = Field(None, ge=0, le=MAX_SEED, description="default: simulation.seed")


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


class GeometricGraph(_BuiltGraph):
    """``kind = "geometric"``: agents within ``radius`` of each other are neighbours (KD-tree)."""

    kind: Literal["geometric"]
    n: Annotated[Agents, Field(ge=2)]
    radius: float = Field(gt=0, le=MAX_ABS, description="neighbour radius: unit-square units for points = "
                          "'uniform', strategy units for 'x0' / 'targets'")
    points: Literal["uniform", "x0", "targets"] = Field(
        "uniform", description="where the agents sit for the graph: seeded uniform points of the unit square "
                               "(redrawn until connected), the game's x0, or its targets / centres")


class KnnGraph(_BuiltGraph):
    """``kind = "knn"``: symmetrised k-nearest-neighbour graph (KD-tree)."""

    kind: Literal["knn"]
    n: Annotated[Agents, Field(ge=2)]
    k: int = Field(ge=1, le=1000, description="neighbours per agent before symmetrising")
    points: Literal["uniform", "x0", "targets"] = "uniform"


class DirectedRingGraph(_FixedGraph):
    kind: Literal["directed_ring"]
    n: Annotated[Agents, Field(ge=2)]
    weights: float | None = Field(None, ge=MIN_WEIGHT, le=MAX_WEIGHT)


class ExplicitGraph(_FixedGraph):
    kind: Literal["explicit"]
    n: Annotated[Agents, Field(ge=2)] | None = None
    edges: list[list[int]] | None = None
    adjacency: list[list[Weight]] | None = None
    weights: RangeWeights | None = Field(None, description="one weight or one per edge")
    directed: bool = False


class ProximityGraph(_Section):
    """``kind = "proximity"``: robots linked by radio range (:class:`robots_nash.model.topology.Proximity`).

    Distances are between the plant's positions in metres (MuJoCo's qpos; the ideal plant's strategies).
    """

    kind: Literal["proximity"]
    n: Annotated[Agents, Field(ge=2)] | None = Field(None, description="default: the game's N")
    radius_m: float = Field(gt=0, le=MAX_ABS, description="a link forms at distance <= radius_m (m)")
    drop_radius_m: float | None = Field(None, gt=0, le=MAX_ABS, description="an existing link breaks beyond "
                                        "this distance (m), >= radius_m (hysteresis); default radius_m")
    update_every: int = Field(1, ge=1, le=MAX_STEPS, description="re-evaluate the links every this many steps")
    union_window_s: float | None = Field(None, gt=0, le=MAX_STEPS, description="window (s) of the union-"
                                         f"connectivity report (default {DEFAULT_UNION_WINDOW_S:g})")


def _dwell(model: type[BaseModel]) -> type[BaseModel]:
    """``model`` with a ``dwell_s`` field: one entry of ``graph.graphs`` (a switching schedule)."""

    def _no_extras(self):
        for key in ("link_failure", "union_window_s"):
            if getattr(self, key) is not None:
                raise PydanticCustomError("switching_entry", f"no {key} in an entry of graph.graphs (set "
                                          f"graph.union_window_s on the switching graph itself)",
                                          {"got": f"{key} set in the entry"})
        return self

    return type(f"Switching{model.__name__}", (model,), {
        "__annotations__": {"dwell_s": float},
        "dwell_s": Field(gt=0, le=MAX_STEPS, description="time (s) this graph is used before the next one"),
        "__doc__": f"An entry of ``graph.graphs``: {model.__name__} with its dwell time.",
        "_no_extras": model_validator(mode="after")(_no_extras)})


#: The fixed kinds a switching schedule may list (directed graphs are refused by the cross-field rules).
FIXED_GRAPHS = (RingGraph, PathGraph, StarGraph, CompleteGraph, GridGraph, RandomGraph, GeometricGraph, KnnGraph,
                DirectedRingGraph, ExplicitGraph)
SWITCHING_ENTRIES = tuple(_dwell(m) for m in FIXED_GRAPHS)
SwitchingEntry = Annotated[Union[SWITCHING_ENTRIES], Field(discriminator="kind")]  # noqa: UP007


class SwitchingGraph(_Section):
    """``kind = "switching"``: ``graphs`` cycled, each for its ``dwell_s``
    (:class:`robots_nash.model.topology.Switching`); each may be disconnected."""

    kind: Literal["switching"]
    graphs: list[SwitchingEntry] = Field(min_length=1, description="the schedule: fixed graphs with dwell_s each")
    union_window_s: float | None = Field(None, gt=0, le=MAX_STEPS, description="window (s) of the union-"
                                         f"connectivity report (default {DEFAULT_UNION_WINDOW_S:g})")


GraphConfig = Annotated[RingGraph | PathGraph | StarGraph | CompleteGraph | GridGraph
                        | RandomGraph | GeometricGraph | KnnGraph | DirectedRingGraph | ExplicitGraph
                        | ProximityGraph | SwitchingGraph,
                        Field(discriminator="kind")]
GRAPH_KINDS = {m.model_fields["kind"].annotation.__args__[0]: m
               for m in (*FIXED_GRAPHS, ProximityGraph, SwitchingGraph)}
#: The kinds of an entry of ``graph.graphs``.
SWITCHING_KINDS = {m.model_fields["kind"].annotation.__args__[0]: m for m in SWITCHING_ENTRIES}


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
    def _fill(self) -> CournotConfig:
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
    """``[faults]``: communication faults (:class:`robots_nash.model.network.Faults`); absent = none."""

    loss: float = Field(0.0, ge=0, lt=1, description="per-link loss probability")
    delay_steps: Annotated[Any, BeforeValidator(_delay)] = Field(
        0, description="delivery delay in steps: fixed or [low, high]")
    quantum: Annotated[float, AfterValidator(_quantum)] = Field(
        0.0, ge=0, le=MAX_ABS, description=f"broadcasts rounded to multiples of this (0 or >= {MIN_QUANTUM:g})")
    seed: int | None = Field(None, ge=0, le=MAX_SEED, description="default: simulation.seed")


# ---- [plant], [output] ----------------------------------------------------------------------
class PlantConfig(_Section):
    """``[plant]``: MuJoCo options (ignored by the ideal plant); see :func:`robots_nash.physics.scene.build_scene`."""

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
    """``[output]``: video options for ``run`` (``video.mp4``, plus ``video.gif`` if ``gif``, and the
    stills ``final.png`` / ``poster.png``)."""

    video: bool = True
    gif: bool = Field(False, description="also write video.gif")
    camera: Literal["top", "persp"] = "top"
    layout: Literal["panel", "scene", "view"] = Field(
        "panel", description="panel: view + legend and live plots; scene: view under a HUD strip; view: bare")
    fps: int = Field(30, ge=1, le=240)
    speed: float = Field(1.0, gt=0, le=1000, description="playback speed-up (1 = real time)")
    width: int = Field(1280, ge=16, le=1920, description="pixels, even (checked when a video is made)")
    height: int = Field(720, ge=16, le=1080, description="pixels, even (checked when a video is made)")
    # How the frame, the layout and the plan's size fit together is checked only when a video is made
    # (Setup.video_settings): a file run with --no-video or video = false is held to the types above.


class SafetyConfig(_Section):
    """``[safety]``: the barrier-certificate safety filter (:mod:`robots_nash.model.safety`); absent = none.

    Distances are in metres (strategy units times ``plant.scale``); the walls are the top camera's
    visible rectangle (what the video shows) moved ``arena_margin_m`` inwards.
    """

    enabled: bool = True
    min_distance_m: float = Field(gt=0, le=1e3, description="smallest allowed distance between robot centres (m)")
    arena_margin_m: float = Field(0.0, ge=0, le=1e3, description="walls this far inside the visible arena (m)")
    walls: bool = Field(True, description="keep the robots inside the arena")
    k0: float = Field(4.0, gt=0, le=MAX_GAIN, description="barrier gain on h (1/s^2)")
    k1: float = Field(4.0, gt=0, le=MAX_GAIN, description="barrier gain on dh/dt (1/s)")
    sensing_radius_m: float | None = Field(None, gt=0, le=1e4, description="neighbours within this distance "
                                           "are considered (m); default 5 min_distance_m")
    swerve: float = Field(1.0, ge=0, le=MAX_GAIN, description="keep-right gain breaking head-on symmetry (1/s)")
    split: Literal["half", "own", "blend"] = Field("half", description="how a pair's barrier is shared: 'half' "
                                                   "(Robotarium), 'own' (each robot answers for its own velocity: "
                                                   "never infeasible while braking fits ctrl_limit) or 'blend' (own "
                                                   "unless the pair closes: settles crowds)")
    blend_speed_m_s: float = Field(0.05, gt=0, le=1e3, description="with split = 'blend': the closing speed "
                                   "(m/s) from which a pair's rows are shared as 'half' (below it, towards 'own')")

    def problems(self, dim: int) -> list[str]:
        """Rules spanning several fields (``"path: expected ..., got ..."``), for a game of dimension ``dim``."""
        out = []
        if dim != 2:
            out.append(f"safety: expected a planar game (2-D strategies: the filter keeps robots apart in the "
                       f"plane; 1-D robots ride rails of their own), got {dim}-D strategies")
        if self.sensing_radius_m is not None and not self.sensing_radius_m > self.min_distance_m:
            out.append(f"safety.sensing_radius_m: expected > safety.min_distance_m = {self.min_distance_m:g}, "
                       f"got {self.sensing_radius_m:g}")
        return out


class Scenario(_Section):
    """A whole scenario file."""

    name: Name | None = None
    description: Description = ""
    simulation: SimulationConfig
    rule: RuleConfig
    communication: CommunicationConfig
    graph: GraphConfig
    game: GameConfig
    plant: PlantConfig = PlantConfig()
    output: OutputConfig = OutputConfig()
    faults: FaultsConfig | None = None
    safety: SafetyConfig | None = None

    @model_validator(mode="after")
    def _defaults(self) -> Scenario:
        entries = self.graph.graphs if isinstance(self.graph, SwitchingGraph) else [self.graph]
        for g in entries:
            if isinstance(g, _BuiltGraph) and g.seed is None:
                g.seed = self.simulation.seed
        failure = getattr(self.graph, "link_failure", None)
        if failure is not None and failure.seed is None:
            failure.seed = self.simulation.seed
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
            "faults": FaultsConfig, "safety": SafetyConfig}


