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
3. building the core objects (:mod:`robots_nash.model.graphs`, :mod:`robots_nash.model.games`) and
   solving for the NE; their :class:`~robots_nash.errors.ParameterError` /
   :class:`~robots_nash.errors.AssumptionError` are re-reported against the field.

The choices of ``communication.scheme``, ``simulation.plant``, ``graph.kind`` and ``game.kind``
are the registries' (:mod:`robots_nash.model.registry`); each kind's table is a pydantic model
next to the kind that checks its own cross-field rules (``problems()``, pass 2) and builds its
object (``build()``, pass 3), so that a kind registered anywhere is a choice here with no other edit.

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
from .loading import (
    apply_overrides,
    cross_check,
    describe_value,
    game_size,
    graph_size,
    load_scenario,
    parse_override,
    read_toml,
    recorded_bytes,
    strategy_dim,
    validate_scenario,
)
from .schema import (
    GAME_KINDS,
    GRAPH_KINDS,
    MAX_ABS,
    MAX_AGENTS,
    MAX_CONDITION,
    MAX_DEPTH,
    MAX_DIM,
    MAX_FILE_BYTES,
    MAX_GAIN,
    MAX_PROBLEMS,
    MAX_STEPS,
    PAPER_COURNOT,
    QUICK_SOLVER_ITERATIONS,
    RECORD_BUDGET_BYTES,
    SECTIONS,
    Agents,
    CommunicationConfig,
    CompleteGraph,
    Coord,
    CournotConfig,
    CoverageConfig,
    DirectedRingGraph,
    ExplicitGraph,
    FaultsConfig,
    GameConfig,
    GraphConfig,
    GridGraph,
    NonNegNumbers,
    NumberList,
    Numbers,
    OutputConfig,
    PathGraph,
    PlantConfig,
    Points,
    RandomGraph,
    RangeWeights,
    RingGraph,
    RuleConfig,
    Scenario,
    ScenarioError,
    SimulationConfig,
    StarGraph,
    Weight,
)
from .setup import PAPER_CONSTANTS, Setup, build_game, build_graph, build_setup, load_setup, solver_tolerance

__all__ = ["Agents", "CommunicationConfig", "CompleteGraph", "Coord", "CournotConfig", "CoverageConfig",
           "DirectedRingGraph", "ExplicitGraph", "FaultsConfig", "GAME_KINDS", "GRAPH_KINDS", "GameConfig",
           "GraphConfig", "GridGraph", "MAX_ABS", "MAX_AGENTS", "MAX_CONDITION", "MAX_DEPTH", "MAX_DIM",
           "MAX_FILE_BYTES", "MAX_GAIN", "MAX_PROBLEMS", "MAX_STEPS", "NonNegNumbers", "NumberList", "Numbers",
           "OutputConfig", "PAPER_CONSTANTS", "PAPER_COURNOT", "PathGraph", "PlantConfig", "Points",
           "QUICK_SOLVER_ITERATIONS", "RECORD_BUDGET_BYTES", "RandomGraph", "RangeWeights", "RingGraph",
           "RuleConfig", "SECTIONS", "Scenario", "ScenarioError", "Setup", "SimulationConfig", "StarGraph",
           "Weight", "apply_overrides", "build_game", "build_graph", "build_setup", "cross_check", "describe_value",
           "game_size", "graph_size", "load_scenario", "load_setup", "parse_override", "read_toml",
           "recorded_bytes", "solver_tolerance", "strategy_dim", "validate_scenario"]
