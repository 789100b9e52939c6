"""Command-line flags generated from a config dataclass, so a field, its default and its documentation are
written once (the dataclass) and the CLI follows: ``--reasoner-steps`` for ``reasoner_steps``, its type
from the annotation, its help from the attribute's docstring, its default from the dataclass. Nested
sub-configs are reached by dotted names (``train.reasoner.prompt_length``), and ``with_values`` builds the
nested config back from the parsed values.

A command names only what the dataclass cannot say: a flag spelled otherwise (``--trajectories`` for
``n_trajectories``), the choices of a string field, a stricter value type (``positive_int``), the default
as help states it when the value alone says little (``None``: "the policy's serving.json"), an argument
group, and the fields it parses itself (a dict of several flags, say).

Kinds of field: ``int``, ``float``, ``str``, ``Path`` (each optionally ``| None``); ``bool`` (``--x`` /
``--no-x``, or ``store_true`` through ``options``); ``bool | None`` or a bool named in ``kinds`` as
``on|off``: ``--x on|off``, None when not given; ``tuple[int, ...]`` / ``tuple[str, ...]``: ``--x A B ...``.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from deder_msgs_py.attribute_docs import field_docs

from deder_training.arg_types import on_off

__all__ = ["add_config_flags", "add_options", "dotted_get", "field_docs", "flag_name", "names_of",
           "options_from_args", "values_from_args", "with_values"]


def flag_name(field: str) -> str:
    """``reasoner_steps`` -> ``--reasoner-steps``."""
    return "--" + field.replace("_", "-")


def dotted_get(obj: Any, dest: str) -> Any:
    """``dotted_get(config, "train.reasoner.prompt_length")``: a field of a nested dataclass."""
    for name in dest.split("."):
        obj = getattr(obj, name)
    return obj


def with_values(obj: Any, values: Mapping[str, Any]) -> Any:
    """A copy of the (nested) dataclass ``obj`` with ``values`` set, keyed by dotted field name; each
    sub-config touched is rebuilt, so its own checks run on the new values. A name that is no field is a
    ValueError naming the sub-config and its fields."""
    top: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for dest, value in values.items():
        head, _, rest = dest.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            top[head] = value
    known = {f.name for f in dataclasses.fields(obj)}
    unknown = sorted((set(top) | set(nested)) - known)
    if unknown:
        raise ValueError(f"{type(obj).__name__} has no field {unknown[0]!r}; its fields: {sorted(known)}")
    for head, sub in nested.items():
        inner = getattr(obj, head)
        if not dataclasses.is_dataclass(inner):
            raise ValueError(f"{type(obj).__name__}.{head} has no fields of its own (given {sorted(sub)})")
        top[head] = with_values(inner, sub)
    return dataclasses.replace(obj, **top)


def _kind(annotation: Any) -> tuple[str, bool]:
    """A field's flag type and whether None is allowed (``str | None``)."""
    text = annotation.__name__ if isinstance(annotation, type) else str(annotation)  # int, or tuple[int, ...]
    text = text.replace(" ", "")
    optional = text.endswith("|None")
    text = text.removesuffix("|None")
    if text in ("int", "float", "str", "bool"):
        return ("on|off" if text == "bool" and optional else text), optional
    if text in ("Path", "pathlib.Path"):
        return "path", optional
    if text.startswith("tuple[int"):
        return "ints", optional
    if text.startswith("tuple[str"):
        return "strs", optional
    raise TypeError(f"config_cli: no flag type for a field annotated {annotation!r}; parse it in the command")


def add_config_flags(parser: argparse.ArgumentParser | argparse._ArgumentGroup, cls: type, defaults: Any,
                     fields: Iterable[str], *, flags: Mapping[str, str] | None = None,
                     choices: Mapping[str, Iterable[str]] | None = None,
                     defaults_of: Mapping[str, Any] | None = None, types: Mapping[str, Callable] | None = None,
                     kinds: Mapping[str, str] | None = None, shown: Mapping[str, str] | None = None,
                     options: Mapping[str, Mapping[str, Any]] | None = None) -> list[str]:
    """Add one flag per named field of the dataclass ``cls`` to ``parser``.

    A field of a nested sub-config is named by its dotted path (``train.reasoner_steps``); its flag's
    ``dest`` is that path, and its flag ``--`` + the last part (``--reasoner-steps``) unless ``flags``
    spells it otherwise.

    Args:
        defaults: an instance whose values are the flags' defaults (``defaults_of`` overrides one; a None
            there leaves the flag unset, for a preset to fill in).
        flags: a field's flag when it is not ``--last-part``.
        choices: the allowed values of a field, by dotted name.
        types: a value type stricter than the annotation's (``positive_int`` for an ``int``).
        kinds: ``"on|off"`` for a bool field whose flag reads ``--x on|off`` (default None: not given).
        shown: the default as help states it (``""``: the field's docstring says it already).
        options: further ``add_argument`` keywords of a field (``nargs``, ``const``, ``required``,
            ``action="store_true"``, ``metavar``), applied last.

    Returns:
        The dotted names added, for ``values_from_args``.
    """
    flags, choices, defaults_of = flags or {}, choices or {}, defaults_of or {}
    types, kinds, shown, options = types or {}, kinds or {}, shown or {}, options or {}
    added = []
    for dest in fields:
        parent, _, name = dest.rpartition(".")
        owner = type(dotted_get(defaults, parent)) if parent else cls
        annotations = {f.name: f.type for f in dataclasses.fields(owner)}
        if name not in annotations:
            raise KeyError(f"config_cli: {owner.__name__} has no field {name!r} ({dest})")
        kind, _ = _kind(annotations[name])
        kind = kinds.get(dest, kind)
        default = defaults_of[dest] if dest in defaults_of else (None if kind == "on|off" else dotted_get(defaults, dest))
        parser.add_argument(flags.get(dest, flag_name(name)), dest=dest, **{
            **_argument(kind, types.get(dest), default), "help": _help(owner, name, dest, defaults, default, shown),
            **({"choices": list(choices[dest]), "metavar": None} if dest in choices else {}), **options.get(dest, {})})
        added.append(dest)
    return added


def _argument(kind: str, value_type: Callable | None, default: Any) -> dict[str, Any]:
    """``add_argument``'s keywords for a kind of field."""
    options: dict[str, Any] = {"default": list(default) if isinstance(default, tuple) else default}
    if kind == "bool":
        options["action"] = argparse.BooleanOptionalAction
    elif kind == "on|off":
        options.update(type=on_off, metavar="on|off")
    elif kind in ("ints", "strs"):
        options.update(type=value_type or (int if kind == "ints" else str), nargs="+",
                       metavar="N" if kind == "ints" else "TEXT")
    else:
        options["type"] = value_type or {"int": int, "float": float, "str": str, "path": Path}[kind]
        options["metavar"] = {"int": "N", "float": "X", "str": "TEXT", "path": "PATH"}[kind]
    return options


def _help(owner: type, name: str, dest: str, defaults: Any, default: Any, shown: Mapping[str, str]) -> str:
    """The field's docstring and its default (``shown``'s text, else the value)."""
    if dest in shown:
        value = shown[dest]
    else:
        value = dotted_get(defaults, dest) if default is None else default
        value = " ".join(map(str, value)) if isinstance(value, tuple | list) else value
    suffix = f" (default: {value})" if value != "" else ""
    return (field_docs(owner).get(name, "") + suffix).replace("%", "%%")


def names_of(cls: type, *, without: Iterable[str] = ()) -> tuple[str, ...]:
    """The fields of the dataclass ``cls`` in order, less ``without``."""
    return tuple(f.name for f in dataclasses.fields(cls) if f.name not in set(without))


def options_from_args(args: argparse.Namespace, cls: type, names: Iterable[str] | None = None) -> Any:
    """The frozen dataclass ``cls`` of a command's options from its parsed flags (a list as the tuple the
    field holds); the fields not in ``names`` keep their defaults."""
    names = names_of(cls) if names is None else names
    return cls(**{name: tuple(v) if isinstance(v := getattr(args, name), list) else v for name in names})


def values_from_args(args: argparse.Namespace, names: Iterable[str], fallback: Mapping[str, Any]) -> dict[str, Any]:
    """The parsed values of ``names`` (dotted); one left unset (None) takes ``fallback[name]`` (a preset's
    value or the dataclass default), and a list becomes the tuple the dataclass holds."""
    out = {}
    for name in names:
        value = getattr(args, name)
        if value is None:
            value = fallback[name]
        out[name] = tuple(value) if isinstance(value, list) else value
    return out


def add_options(parser: argparse.ArgumentParser | argparse._ArgumentGroup, cls: type,
                fields: Iterable[str] | None = None, **keywords: Any) -> list[str]:
    """``add_config_flags`` for a command's own options dataclass: its defaults, all its fields unless
    ``fields`` names some."""
    return add_config_flags(parser, cls, cls(), names_of(cls) if fields is None else fields, **keywords)
