"""The registries of kinds: a kind registered by one module (here: by a test) is a choice of the
scenario schema and builds through a scenario dict with no other edit; names are taken once; an
unknown name is refused with the registry's choices, naming the field."""
from __future__ import annotations

from typing import ClassVar

import numpy as np
import pytest
from pydantic import Field

from robots_nash.app.config import ScenarioError, build_setup, validate_scenario
from robots_nash.app.config.schema import GAME_KINDS, GRAPH_KINDS, Scenario
from robots_nash.errors import ParameterError
from robots_nash.model.communication import Periodic, Scheme
from robots_nash.model.fields import GameConfigBase
from robots_nash.model.games import Game
from robots_nash.model.graph_kinds import BuiltGraph
from robots_nash.model.graphs import from_edges
from robots_nash.model.registry import GAMES, GRAPHS, PLANTS, SCHEMES, TOPOLOGIES, Registry


def ring_scenario(**tables) -> dict:
    """Four agents with quadratic pulls on a ring; ``tables`` replace whole sections."""
    raw = {"simulation": {"duration_s": 0.1, "dt_s": 0.01},
           "rule": {"k": 4.0, "alpha": 5.0},
           "communication": {"scheme": "continuous"},
           "graph": {"kind": "ring", "n": 4},
           "game": {"kind": "coverage", "targets": [[1, 0], [0, 1], [-1, 0], [0, -1]], "beta": 0.5,
                    "gamma": 1.0, "kappa": 1.0}}
    raw.update(tables)
    return raw


@pytest.fixture
def registered():
    """Register kinds for one test and forget them afterwards (the schema drops them again)."""
    added: list[tuple[Registry, str]] = []

    def add(registry: Registry, name: str, **kwargs):
        def deco(cls):
            out = registry.register(name, **kwargs)(cls)
            added.append((registry, name))
            return out
        return deco

    yield add
    for registry, name in reversed(added):
        registry.unregister(name)


# ---- a game of one's own ------------------------------------------------------------------------
class PullConfig(GameConfigBase):
    """``J_i = (s / 2) ||x_i - q_i||^2``: the NE is the points ``q_i`` (worked out by hand)."""

    points: list[list[float]] = Field(min_length=2)
    s: float = Field(gt=0)
    renames: ClassVar[dict[str, str]] = {"centers": "points"}

    def n_agents(self) -> int:
        return len(self.points)

    def strategy_dim(self) -> int:
        return len(self.points[0])


class PullGame(Game):
    def __init__(self, points, s):
        q = np.asarray(points, dtype=float)
        super().__init__(q.shape[0], q.shape[1], 0.0, q)
        self.q, self.s = q, float(s)

    def smooth_gradient(self, X):
        N = self.n_agents
        return self.s * (X[np.arange(N), np.arange(N)] - self.q)

    def smooth_cost(self, x):
        return 0.5 * self.s * np.sum((x - self.q) ** 2, axis=-1)


def test_a_registered_game_is_a_choice_and_builds(registered):
    registered(GAMES, "pull", config=PullConfig)(PullGame)
    assert "pull" in GAME_KINDS and GAME_KINDS["pull"] is PullConfig
    q = [[2.0, 0.0], [0.0, 3.0], [-1.0, 0.0], [0.0, -2.0]]
    s = validate_scenario(ring_scenario(game={"kind": "pull", "points": q, "s": 2.0}))
    assert isinstance(s.game, PullConfig)
    setup = build_setup(s)
    assert isinstance(setup.game, PullGame) and setup.game.s == 2.0
    np.testing.assert_allclose(setup.nash.x, q, atol=1e-9)  # the NE of the separable pulls: x_i = q_i
    with pytest.raises(ScenarioError, match=r"game\.s: expected > 0"):
        validate_scenario(ring_scenario(game={"kind": "pull", "points": q, "s": -1.0}), "t.toml")


def test_an_unregistered_game_is_no_choice_again(registered):
    registered(GAMES, "pull", config=PullConfig)(PullGame)
    GAMES.unregister("pull")
    with pytest.raises(ScenarioError) as info:
        validate_scenario(ring_scenario(game={"kind": "pull", "points": [[0, 0], [1, 1]], "s": 1.0}), "t.toml")
    assert f"t.toml: game.kind: expected one of {', '.join(map(repr, GAMES.names()))}, got 'pull'" in str(info.value)


# ---- a scheme of one's own ------------------------------------------------------------------------
class EveryOther(Scheme):
    """Everyone broadcasts at every second step (a Python scheme: the loop's hook)."""

    def decide(self, step, err2, net):
        return np.full(self.n_agents, step % 2 == 0)


def test_a_registered_scheme_is_a_choice_and_builds(registered):
    registered(SCHEMES, "every_other", theorem=None, params=())(EveryOther)
    assert "every_other" in SCHEMES.names()
    s = validate_scenario(ring_scenario(communication={"scheme": "every_other"}))
    setup = build_setup(s)
    scheme = setup.make_scheme()
    assert type(scheme) is EveryOther and scheme.name == "every_other"
    assert setup.theorem_for() is None and setup.theorem_for("event") == "Theorem 4"
    assert setup.theory_warnings(scheme="every_other") == setup.theory_warnings(scheme="static")  # no theorem


# ---- a graph kind of one's own --------------------------------------------------------------------
class WheelGraph(BuiltGraph):
    """A hub 0 joined to a ring of the others."""

    n: int = Field(ge=4)

    def build(self, game=None, connected=True):
        rim = [[i, i % (self.n - 1) + 1] for i in range(1, self.n)]
        return from_edges(self.n, [[0, i] for i in range(1, self.n)] + rim, f"wheel({self.n})", self.weights,
                          self.seed)


def test_a_registered_graph_kind_is_a_choice_of_graph_and_of_a_switching_entry(registered):
    registered(GRAPHS, "wheel")(WheelGraph)
    assert "wheel" in GRAPH_KINDS
    setup = build_setup(validate_scenario(ring_scenario(graph={"kind": "wheel", "n": 4})))
    assert setup.graph.name == "wheel(4)" and len(setup.graph.edges) == 2 * 6  # 3 spokes + 3 rim edges, both ways
    sw = {"kind": "switching", "graphs": [{"kind": "wheel", "n": 4, "dwell_s": 0.05},
                                          {"kind": "ring", "n": 4, "dwell_s": 0.05}]}
    setup = build_setup(validate_scenario(ring_scenario(graph=sw)))
    assert [g.name for g in setup.topology.graphs] == ["wheel(4)", "ring(4)"]


# ---- names are taken once; unknown names list the choices ------------------------------------------
def test_a_duplicate_name_is_refused():
    class Other(Scheme):
        pass

    with pytest.raises(ParameterError, match="a name not yet registered"):
        SCHEMES.register("periodic")(Other)
    assert SCHEMES["periodic"].cls is Periodic


def test_a_name_must_be_an_identifier():
    with pytest.raises(ParameterError, match="an identifier"):
        GAMES.register("my game")


def test_unknown_names_list_the_choices_naming_the_field():
    with pytest.raises(ParameterError) as info:
        SCHEMES["smoke_signals"]
    assert str(info.value).startswith(f"communication.scheme: expected one of {SCHEMES.choices()}")
    with pytest.raises(ScenarioError) as info:
        validate_scenario(ring_scenario(communication={"scheme": "smoke_signals"}), "t.toml")
    assert f"t.toml: communication.scheme: expected {SCHEMES.choices()}, got 'smoke_signals'" in str(info.value)
    with pytest.raises(ScenarioError) as info:
        validate_scenario(ring_scenario(graph={"kind": "hypercube", "n": 4}), "t.toml")
    kinds = ", ".join(map(repr, GRAPHS.names() + TOPOLOGIES.names()))
    assert f"t.toml: graph.kind: expected one of {kinds}, got 'hypercube'" in str(info.value)
    with pytest.raises(ScenarioError, match=f"simulation.plant: expected {PLANTS.choices()}"):
        validate_scenario(ring_scenario(simulation={"duration_s": 0.1, "dt_s": 0.01, "plant": "gazebo"}), "t.toml")


def test_the_schema_choices_are_the_registries():
    fields = Scenario.model_fields
    assert set(GRAPH_KINDS) == set(GRAPHS.names()) | set(TOPOLOGIES.names())
    assert set(GAME_KINDS) == set(GAMES.names())
    sim = fields["simulation"].annotation.model_fields["plant"]
    assert set(sim.annotation.__args__) == set(PLANTS.names()) and sim.default == PLANTS.where("default")[0]
