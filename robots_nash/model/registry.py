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

A kind's config model (the pydantic model of its scenario table) gets its ``kind`` field set to
``Literal[name]`` when it registers, so the name is not written a second time; the scenario schema
listens (:meth:`Registry.subscribe`) and rebuilds its choices whenever a kind registers.
"""
from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal, TypeVar

from ..errors import ParameterError

__all__ = ["ConfigView", "ESTIMATORS", "Entry", "GAMES", "GRAPHS", "PLANTS", "ROBOTS", "Registry", "SCHEMES",
           "TOPOLOGIES"]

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
        self._listeners: list[Callable[[], None]] = []

    def register(self, name: str, *, config: type | None = None, **facts: Any) -> Callable[[T], T]:
        """Class decorator: register the class under ``name`` with its ``config`` model and ``facts``.

        ``config`` (a pydantic model with a ``kind`` field; by default the class itself when it is
        one) gets ``kind: Literal[name]``. Registering
        a name twice is an error unless it is the same class again (a module reloaded); a kind of
        your own therefore cannot silently replace a built-in one.
        """
        if not isinstance(name, str) or not name.isidentifier():
            raise ParameterError(f"{self.kind} name", "an identifier (letters, digits, _)", name)

        def add(cls: T) -> T:
            old = self._entries.get(name)
            if old is not None and old.cls.__qualname__ != cls.__qualname__:
                raise ParameterError(f"{self.kind} name", f"a name not yet registered (taken by "
                                     f"{old.cls.__module__}.{old.cls.__qualname__})", name)
            cls.name = name
            # a config model registered as its own kind (a graph kind: the table builds the graph)
            model = config if config is not None or "kind" not in getattr(cls, "model_fields", {}) else cls
            if model is not None:
                _tag(model, name)
            self._entries[name] = Entry(name, cls, model, MappingProxyType(dict(facts)))
            self._changed()
            return cls

        return add

    def unregister(self, name: str) -> None:
        """Forget ``name`` (a kind a test registered); the schema drops it from its choices."""
        if self._entries.pop(name, None) is not None:
            self._changed()

    def subscribe(self, listener: Callable[[], None]) -> None:
        """Call ``listener()`` after every change of this registry (the schema rebuilds its choices)."""
        self._listeners.append(listener)

    def _changed(self) -> None:
        for listener in list(self._listeners):
            listener()

    def configs(self) -> dict[str, type]:
        """``{name: config model}`` of the kinds that have one, in registration order."""
        return {e.name: e.config for e in self._entries.values() if e.config is not None}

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


def _tag(config: type, name: str) -> None:
    """Give the pydantic model ``config`` the field ``kind: Literal[name]`` (its scenario tag)."""
    from pydantic.fields import FieldInfo

    field_info = config.model_fields.get("kind")
    if field_info is not None and field_info.annotation == Literal[name]:
        return
    config.model_fields["kind"] = FieldInfo.from_annotation(Literal[name])  # type: ignore[index]
    config.model_rebuild(force=True)


class ConfigView(Mapping):
    """A live read-only ``{name: config model}`` over one or more registries (``GAME_KINDS``)."""

    def __init__(self, *registries: Registry):
        self._registries = registries

    def _merged(self) -> dict[str, type]:
        out: dict[str, type] = {}
        for registry in self._registries:
            out.update(registry.configs())
        return out

    def __getitem__(self, name: str) -> type:
        return self._merged()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._merged())

    def __len__(self) -> int:
        return len(self._merged())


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
