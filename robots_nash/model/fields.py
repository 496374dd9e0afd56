"""Field types and limits shared by the scenario tables of every kind (pydantic only).

The config model of a kind lives next to the kind (:mod:`robots_nash.model.games`,
:mod:`robots_nash.model.graph_kinds`, ...); the types they share are here, below both the model
and the application layer (:mod:`robots_nash.app.config.schema` re-exports them).
"""
from __future__ import annotations

import math
import reprlib
from typing import Annotated, Any, ClassVar

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field
from pydantic_core import PydanticCustomError

from .registry import GAMES

__all__ = ["Agents", "Coord", "DEFAULT_MEMORY_GIB", "DEFAULT_UNION_WINDOW_S", "Description", "GameConfigBase",
           "GraphConfigBase", "KindConfig", "LinkFailureConfig", "MAX_ABS", "MAX_AGENTS", "MAX_CONDITION", "MAX_DEPTH",
           "MAX_DESCRIPTION_CHARS", "MAX_DIM", "MAX_FILE_BYTES", "MAX_GAIN", "MAX_MEMORY_GIB", "MAX_NAME_CHARS",
           "MAX_PROBLEMS", "MAX_SEED", "MAX_STEPS", "MAX_WEIGHT", "MIN_QUANTUM", "MIN_WEIGHT", "Name", "NonNegNumbers",
           "NumberList", "Numbers", "Points", "QUICK_SOLVER_ITERATIONS", "RECORD_BUDGET_BYTES", "RangeWeights",
           "Section", "Weight", "describe_value", "numbers", "text"]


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

# ---- number types -----------------------------------------------------------------------
def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def numbers(ge: float | None = None, gt: float | None = None, le: float | None = MAX_ABS,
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


def text(max_chars: int, single_line: bool):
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


#: The top-level ``name`` (one line, used as figure and table titles) and ``description``.
Name = text(MAX_NAME_CHARS, single_line=True)
Description = text(MAX_DESCRIPTION_CHARS, single_line=False)
NonNegNumbers = numbers(ge=0.0)
Numbers = numbers()
NumberList = numbers(scalar=False)
#: One coordinate of a point (targets, x0): finite, |x| <= MAX_ABS.
Coord = Annotated[float, Field(ge=-MAX_ABS, le=MAX_ABS)]
Points = list[list[Coord]]


class Section(BaseModel):
    """A scenario table: unknown keys refused, strict types, no inf / nan."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False,
                              validate_assignment=False)



Agents = Annotated[int, Field(le=MAX_AGENTS)]
RangeWeights = numbers(gt=0.0, ge=MIN_WEIGHT, le=MAX_WEIGHT,
                        text=f"> 0 (in [{MIN_WEIGHT:g}, {MAX_WEIGHT:g}])")
Weight = Annotated[float, Field(ge=0, le=MAX_WEIGHT)]


#: Default ``graph.union_window_s`` (s): the window of the union-connectivity report of a changing graph.
DEFAULT_UNION_WINDOW_S = 1.0


class LinkFailureConfig(Section):
    """``[graph.link_failure]``: each edge of a fixed undirected graph fails and recovers as a seeded
    two-state Markov chain (:class:`robots_nash.model.topology.LinkFailure`); absent = links never fail."""

    mean_up_s: float = Field(gt=0, le=MAX_STEPS, description="mean time a link stays up (s)")
    mean_down_s: float = Field(gt=0, le=MAX_STEPS, description="mean time a link stays down (s)")
    seed: int | None = Field(None, ge=0, le=MAX_SEED, description="default: simulation.seed")



class KindConfig(Section):
    """The scenario table of one registered kind; :meth:`~robots_nash.model.registry.Registry.register`
    sets ``kind`` to ``Literal[<its name>]``."""

    kind: str


class GameConfigBase(KindConfig):
    """The ``[game]`` table of a registered game: it checks itself and builds its :class:`Game`
    (by default the registered class called with the table's fields). A game of your own subclasses
    it and registers with it (``@GAMES.register("mine", config=MyConfig)``): a choice of ``game.kind``."""

    #: Core parameter names (of :class:`~robots_nash.errors.ParameterError`) -> the table's field.
    renames: ClassVar[dict[str, str]] = {}

    def n_agents(self) -> int | None:
        """N declared by the table (None when it cannot be told)."""

    def strategy_dim(self) -> int:
        """n declared by the table (0 when it cannot be told)."""
        return 1

    def problems(self) -> list[str]:
        """Rules spanning several fields, each ``"game.<field>: expected ..., got ..."``."""
        return []

    def is_paper(self) -> bool:
        """True for the paper's game of Section V, numbers unchanged."""
        return False

    def build(self) -> Any:
        """The :class:`~robots_nash.model.games.Game` of the validated table."""
        return GAMES[self.kind].cls(**self.model_dump(exclude={"kind"}))



class GraphConfigBase(KindConfig):
    """The ``[graph]`` table of a registered graph kind (fixed, or a topology that changes): it checks
    itself and builds its graph. A kind of your own subclasses a base of
    :mod:`robots_nash.model.graph_kinds` (fixed) or this one (changing) and registers with it."""

    #: Why the kind needs planar (2-D) strategies, or None when it does not.
    planar_reason: ClassVar[str | None] = None

    def size(self) -> int | None:
        """N declared by the table (None when it cannot be told)."""
        return getattr(self, "n", None)

    def size_field(self) -> str:
        """The field(s) that give N, as messages name them under ``graph.``."""
        return "n"

    def edges_estimate(self, N: int) -> int:
        """Directed edges E (2 per undirected edge) the graph will have (for the memory estimate)."""
        return N * (N - 1)

    def problems(self) -> list[str]:
        """Rules spanning several fields, each ``"graph.<field>: expected ..., got ..."``."""
        return []

    def is_directed(self) -> bool:
        """Whether the graph is a digraph."""
        return False

    def changing(self) -> str | None:
        """What makes the edges change during the run (a kind name, ``"link_failure"``), or None."""
        return None

    def fill_seed(self, seed: int) -> None:
        """Set every seed the table leaves open to ``seed`` (``simulation.seed``)."""

    def build_topology(self, game: Any, positions_m: Any) -> tuple[Any, Any]:
        """``(topology or None, graph at t = 0)`` from the game and the robots' positions (N, n), metres."""
        raise NotImplementedError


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
    shown = _REPR.repr(value)
    return shown if len(shown) <= 80 else shown[:77] + "..."
