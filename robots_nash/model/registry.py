"""The registries of the kinds: each scheme, game, graph, plant and robot names itself once.

A kind's module registers its class under the name scenario files use::

    @SCHEMES.register("periodic", theorem="Theorem 2", params=("period_s",))
    class Periodic(Scheme): ...

Everything that offers a choice of kinds reads the registry: the scenario schema's choices,
the CLI's ``--scheme`` choices, ``compare``, the viewer's scheme cycle and the outputs. No name
of a kind is written out anywhere else. A kind of your own registers the same way, and is then
a choice everywhere.

Facts (keyword arguments of :meth:`Registry.register`) are what the rest of the program asks of
a kind without building it, for example the theorem that covers a scheme.
"""
from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, TypeVar

from ..errors import ParameterError

__all__ = ["ESTIMATORS", "Entry", "GAMES", "GRAPHS", "PLANTS", "ROBOTS", "Registry", "SCHEMES", "TOPOLOGIES"]

T = TypeVar("T", bound=type)


@dataclass(frozen=True)
class Entry:
    """One registered kind.

    Attributes
    ----------
    name : str
        The name scenario files and the CLI use.
    cls : type
        The class (its ``name`` attribute is set to ``name``).
    config : type or None
        The pydantic model of its scenario table, when it has one of its own.
    facts : mapping
        What the kind answers without being built (read-only).
    """

    name: str
    cls: type
    config: type | None = None
    facts: Mapping[str, Any] = field(default_factory=dict)

    def fact(self, key: str, default: Any = None) -> Any:
        """``facts[key]``, or ``default`` when the kind does not say."""
        return self.facts.get(key, default)


class Registry:
    """Names of one kind mapped to their :class:`Entry`, in registration order.

    Parameters
    ----------
    kind : str
        What is registered ("scheme", "game", ...), for messages.
    field : str
        The scenario field that names one (``communication.scheme``), for messages.
    """

    def __init__(self, kind: str, field: str):
        self.kind, self.field = kind, field
        self._entries: dict[str, Entry] = {}

    def register(self, name: str, *, config: type | None = None, **facts: Any) -> Callable[[T], T]:
        """Class decorator: register the class under ``name`` with its ``config`` model and ``facts``.

        Registering a name twice is an error unless it is the same class again (a module
        reloaded); a kind of your own therefore cannot silently replace a built-in one.
        """
        if not isinstance(name, str) or not name.isidentifier():
            raise ParameterError(f"{self.kind} name", "an identifier (letters, digits, _)", name)

        def add(cls: T) -> T:
            old = self._entries.get(name)
            if old is not None and old.cls.__qualname__ != cls.__qualname__:
                raise ParameterError(f"{self.kind} name", f"a name not yet registered (taken by "
                                     f"{old.cls.__module__}.{old.cls.__qualname__})", name)
            cls.name = name
            self._entries[name] = Entry(name, cls, config, MappingProxyType(dict(facts)))
            return cls

        return add

    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order."""
        return tuple(self._entries)

    def choices(self) -> str:
        """The names as a message lists them: ``'a', 'b' or 'c'``."""
        quoted = [repr(n) for n in self._entries]
        return quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " or " + quoted[-1]

    def __getitem__(self, name: str) -> Entry:
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            raise ParameterError(self.field, f"one of {self.choices()}", name) from None

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[Entry]:
        return iter(list(self._entries.values()))

    def __len__(self) -> int:
        return len(self._entries)

    def where(self, key: str, value: Any = True) -> tuple[str, ...]:
        """The names whose fact ``key`` equals ``value``."""
        return tuple(e.name for e in self._entries.values() if e.facts.get(key) == value)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}: {', '.join(self._entries)})"


#: Communication schemes (:mod:`robots_nash.model.communication`).
SCHEMES = Registry("scheme", "communication.scheme")
#: Games (:mod:`robots_nash.model.games`).
GAMES = Registry("game", "game.kind")
#: Fixed graph kinds (:mod:`robots_nash.model.graphs`).
GRAPHS = Registry("graph", "graph.kind")
#: Graphs that change (:mod:`robots_nash.model.topology`).
TOPOLOGIES = Registry("topology", "graph.kind")
#: Plants (:mod:`robots_nash.sim.plant`, :mod:`robots_nash.physics`).
PLANTS = Registry("plant", "simulation.plant")
#: Robot models of the MuJoCo plant (:mod:`robots_nash.physics`).
ROBOTS = Registry("robot", "plant.robot")
#: Estimators of the others' strategies (the paper's full estimate; others to come).
ESTIMATORS = Registry("estimator", "rule.estimator")
