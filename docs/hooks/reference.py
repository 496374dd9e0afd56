"""MkDocs hook: the reference pages generated from the code, so that they cannot drift from it.

A page holds a marker line ``<!-- generated: NAME -->``; at build time it is replaced by
:func:`scenario_markdown` (the pydantic schema of scenario files, walked through its registries),
:func:`cli_markdown` (the argparse parser of ``robots-nash``) or :func:`registries_markdown`
(what each registry of :mod:`robots_nash.model.registry` holds). The tests
(``tests/app/test_docs.py``) call the same functions and check them against the schema and the
parser walked on their own.
"""
from __future__ import annotations

import argparse
import inspect
import re
import tomllib
import types
import typing
from pathlib import Path
from typing import Any

__all__ = ["GENERATORS", "cli_markdown", "field_rows", "on_page_markdown", "registries_markdown",
           "scenario_markdown", "scenario_tables"]

ROOT = Path(__file__).resolve().parents[2]
MARKER = re.compile(r"^<!-- generated: ([a-z_]+) -->$", re.M)
#: Units read off a field's name (the project's convention: ``duration_s``, ``radius_m`` ...).
SUFFIX_UNITS = (("_m_s", "m/s"), ("_s", "s"), ("_m", "m"), ("_kg", "kg"), ("_gib", "GiB"), ("_steps", "steps"))


# ---- types, bounds, defaults -------------------------------------------------------------------
def _type_text(annotation: Any) -> str:
    """A reader's name for a pydantic field type (``number``, ``"a" / "b"``, ``list of ...``)."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if annotation is type(None):
        return "nothing"
    if origin is typing.Literal:
        return " / ".join(f'`"{a}"`' if isinstance(a, str) else f"`{a}`" for a in args)
    if origin is typing.Annotated:
        return _annotated_text(args)
    if origin in (typing.Union, types.UnionType):
        return _union_text(args)
    if origin is list:
        return "list of " + (_type_text(args[0]) if args else "values")
    if hasattr(annotation, "model_fields"):
        return "table"
    return {float: "number", int: "integer", bool: "boolean", str: "string"}.get(annotation, "any")


def _annotated_text(args: tuple) -> str:
    """``Annotated[base, ...]``: the wording of :func:`robots_nash.model.fields.numbers`, else the base's."""
    base, *extra = args
    for item in extra:
        func = getattr(item, "func", None)
        if func is not None:
            want = inspect.getclosurevars(func).nonlocals.get("want")
            if want:
                return want
    return _type_text(base)


def _union_text(args: tuple) -> str:
    """``A | B | None``: the alternatives (None means the field may be left out: see its default)."""
    kept = [a for a in args if a is not type(None)]
    if len(kept) > 1 and all(hasattr(a, "model_fields") for a in kept):
        return "a table, one of " + ", ".join(_kind_of(a) for a in kept)
    return " or ".join(_type_text(a) for a in kept)


def _kind_of(model: Any) -> str:
    """The ``kind`` tag of a registered config model."""
    args = typing.get_args(model.model_fields["kind"].annotation)
    return f"`{args[0]}`" if args else model.__name__


def _bounds(info: Any) -> str:
    """The field's numeric bounds as ``> 0, <= 1`` (also those inside ``Annotated`` metadata)."""
    marks = {"gt": ">", "ge": ">=", "lt": "<", "le": "<=", "min_length": "length >=", "max_length": "length <="}
    out = []
    items = list(info.metadata)
    for arg in typing.get_args(info.annotation):
        for extra in typing.get_args(arg)[1:]:
            items.extend(getattr(extra, "metadata", []))
    for item in items:
        for attr, sign in marks.items():
            value = getattr(item, attr, None)
            if value is not None:
                out.append(f"{sign} {value:g}" if isinstance(value, float | int) else f"{sign} {value}")
    return ", ".join(dict.fromkeys(out))


def _default(info: Any) -> str:
    """``required``, or the default as TOML would write it (``absent`` for None)."""
    if info.is_required():
        return "required"
    value = info.get_default(call_default_factory=True)
    return "absent" if value is None else f"`{_toml(value)}`"


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, _Inline):
        return "{" + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + "}"
    if hasattr(value, "model_dump"):
        return "{...}"
    return repr(value)


def _units(name: str, description: str) -> str:
    for suffix, unit in SUFFIX_UNITS:
        if name.endswith(suffix):
            return unit
    found = re.search(r"\((1/s\^?2?|1/s|N s / m|N|strategy units[^)]*)\)", description or "")
    return found.group(1) if found else ""


# ---- examples from the shipped scenarios --------------------------------------------------------
def _shipped() -> list[dict]:
    out = []
    for path in sorted((ROOT / "scenarios").glob("*.toml")):
        try:
            out.append(tomllib.loads(path.read_text(encoding="utf-8")))
        except (OSError, tomllib.TOMLDecodeError):
            continue
    return out


def _example(table: str, kind: str | None, name: str, info: Any, shipped: list[dict]) -> str:
    """A value of ``table.name`` from a shipped scenario (of that kind), else the default."""
    for data in shipped:
        section = data.get(table) if table else data
        if not isinstance(section, dict) or (kind is not None and section.get("kind") != kind):
            continue
        if name in section and not isinstance(section[name], dict):
            text = _toml(section[name])
            return f"`{name} = {text}`" if len(text) < 60 else f"`{name} = {text[:50]}...`"
    if not info.is_required() and info.get_default() is not None:
        return f"`{name} = {_toml(info.get_default())}`"
    return f"`{name} = {_toml(_made_up(info))}`"


def _made_up(info: Any) -> Any:
    """A valid-looking value of a field no shipped scenario sets and that has no default."""
    annotation = info.annotation
    kept = [a for a in typing.get_args(annotation) if a is not type(None)] if typing.get_origin(annotation) in (
        typing.Union, types.UnionType) else [annotation]
    base = kept[0]
    if typing.get_origin(base) is typing.Literal:
        return typing.get_args(base)[0]
    if hasattr(base, "model_fields"):
        return _Inline({k: _made_up(f) for k, f in base.model_fields.items() if f.is_required()})
    if typing.get_origin(base) is list:
        inner = typing.get_args(base)[0] if typing.get_args(base) else float
        return [[0.0, 0.0], [1.0, 0.0]] if typing.get_origin(inner) is list else [0.5, 1.0]
    return True if base is bool else _made_up_number(info, integer=base is int)


def _made_up_number(info: Any, integer: bool) -> float | int:
    """The field's lower bound (above it when strict), or 1 when that is 0."""
    low = next((getattr(m, a) for m in info.metadata for a in ("gt", "ge") if getattr(m, a, None) is not None), 0)
    if integer:
        return int(low) + (1 if any(getattr(m, "gt", None) is not None for m in info.metadata) else 0) or 1
    return float(low) + 1.0 if low < 1 else float(low)


class _Inline(dict):
    """A table written inline (``{a = 1, b = 2}``)."""


# ---- the scenario reference --------------------------------------------------------------------
def field_rows(model: Any, table: str, kind: str | None, shipped: list[dict]) -> list[tuple[str, ...]]:
    """One row ``(field, type, default, bounds, units, meaning, example)`` per field of ``model``."""
    rows = []
    for name, info in model.model_fields.items():
        description = (info.description or "").replace("|", "\\|")
        rows.append((f"`{name}`", _type_text(info.annotation).replace("|", "\\|"), _default(info), _bounds(info),
                     _units(name, description), description, _example(table, kind, name, info, shipped)))
    return rows


def _table(rows: list[tuple[str, ...]]) -> list[str]:
    head = ["| field | type | default | bounds | units | meaning | example |", "|---|---|---|---|---|---|---|"]
    return head + ["| " + " | ".join(cell or " " for cell in row) + " |" for row in rows]


def _doc(model: Any) -> str:
    text = inspect.cleandoc(model.__doc__ or "").split("\n\n")[0].replace("\n", " ")
    return re.sub(r":[a-z]+:`~?([^`]+)`", r"`\1`", text).replace("``", "`")


def scenario_tables() -> list[tuple[str, str | None, Any]]:
    """``(table, kind, model)`` for every table a scenario file can hold, kinds from the registries."""
    from robots_nash.app.config import schema

    out: list[tuple[str, str | None, Any]] = [("", None, schema.Scenario)]
    out += [(name, None, model) for name, model in schema.SECTIONS.items()]
    out += [("graph", kind, model) for kind, model in schema.GRAPH_KINDS.items()]
    out += [("game", kind, model) for kind, model in schema.GAME_KINDS.items()]
    return out


def _nested(model: Any) -> list[tuple[str, Any]]:
    """Tables inside a table's fields (``graph.link_failure``, a switching schedule's entries)."""
    out = []
    for name, info in model.model_fields.items():
        stack = [info.annotation]
        while stack:
            t = stack.pop()
            if hasattr(t, "model_fields") and name != "graphs":
                out.append((name, t))
            else:
                stack.extend(typing.get_args(t))
    return out


def scenario_markdown() -> str:
    """The scenario file reference: every table and field of the schema, kinds from the registries."""
    shipped, lines, seen = _shipped(), [], set()
    for table, kind, model in scenario_tables():
        if table == "":
            title = "Top level"
        elif kind is None:
            title = f"`[{table}]`"
        else:
            title = f'`[{table}]` with `kind = "{kind}"`'
        lines += [f"## {title}", "", _doc(model), ""]
        rows = field_rows(model, table, kind, shipped)
        if table == "":  # the tables themselves are documented below
            rows = [r for r in rows if r[0].strip("`") in ("name", "description")]
        lines += _table(rows) + [""]
        for name, sub in _nested(model):
            if sub.__name__ in seen or table == "":
                continue
            seen.add(sub.__name__)
            lines += [f"### `{table}.{name}`", "", _doc(sub), ""]
            lines += _table(field_rows(sub, "", None, [])) + [""]
        if kind == "switching":
            entries = model.model_fields["graphs"].annotation
            union = typing.get_args(typing.get_args(entries)[0])[0]
            kinds = ", ".join(_kind_of(m) for m in typing.get_args(union))
            lines += [f"Each entry of `graphs` is the table of one of the fixed kinds {kinds} (the fields above) "
                      "plus `dwell_s` (> 0, s: how long it holds).", ""]
    return "\n".join(lines)


# ---- the CLI reference -----------------------------------------------------------------------------
def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:  # argparse offers no public walk of its subcommands
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _option_rows(parser: argparse.ArgumentParser) -> list[str]:
    rows = ["| argument | value | default | meaning |", "|---|---|---|---|"]
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction | argparse._SubParsersAction):
            continue
        names = ", ".join(f"`{s}`" for s in action.option_strings) or f"`{action.dest.upper()}`"
        if action.nargs == 0:
            value = "flag"
        elif action.choices:
            value = " / ".join(f"`{c}`" for c in action.choices)
        else:
            value = f"`{action.metavar or action.dest.upper()}`"
        if isinstance(action, argparse._AppendAction):
            value += " (repeatable)"
        default = "required" if action.required else ("" if action.default in (None, [], False)
                                                       else f"`{action.default}`")
        rows.append(f"| {names} | {value} | {default} | {(action.help or '').replace('|', '/')} |")
    return rows


def cli_markdown() -> str:
    """Every subcommand of ``robots-nash`` with its arguments, from :func:`robots_nash.app.cli.build_parser`."""
    from robots_nash.app.cli import build_parser

    parser = build_parser()
    lines = ["## `robots-nash`", "", "```text", parser.format_usage().strip(), "```", ""]
    lines += _option_rows(parser) + [""]
    for name, sub in _subparsers(parser).items():
        lines += [f"## `robots-nash {name}`", "", (sub.description or "").strip(), "",
                  "```text", sub.format_usage().strip(), "```", ""]
        lines += _option_rows(sub) + [""]
        if sub.epilog and name == "watch":
            lines += ["```text", sub.epilog.split("\n\n")[0].strip(), "```", ""]
    return "\n".join(lines)


# ---- the registries --------------------------------------------------------------------------
def registries_markdown() -> str:
    """What each registry holds now: its names, classes, config models and facts."""
    from robots_nash.app.config import schema  # noqa: F401 (every built-in kind registered)
    from robots_nash.model import registry

    lines = []
    for attr in ("SCHEMES", "GAMES", "GRAPHS", "TOPOLOGIES", "PLANTS", "ROBOTS", "ESTIMATORS"):
        reg = getattr(registry, attr)
        lines += [f"## `{attr}`", "", f"Registered {reg.kind}s, chosen by `{reg.field}`.", ""]
        if not len(reg):
            lines += ["(none registered yet)", ""]
            continue
        lines += ["| name | class | config model | facts |", "|---|---|---|---|"]
        for entry in reg:
            facts = ", ".join(f"`{k}={v!r}`" for k, v in entry.facts.items())
            config = f"`{entry.config.__module__}.{entry.config.__qualname__}`" if entry.config else ""
            lines.append(f"| `{entry.name}` | `{entry.cls.__module__}.{entry.cls.__qualname__}` | {config} | "
                         f"{facts.replace('|', '/')} |")
        lines.append("")
    return "\n".join(lines)


GENERATORS = {"scenario": scenario_markdown, "cli": cli_markdown, "registries": registries_markdown}


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """Replace each ``<!-- generated: NAME -->`` line by ``GENERATORS[NAME]()``."""
    return MARKER.sub(lambda m: GENERATORS[m.group(1)](), markdown)
