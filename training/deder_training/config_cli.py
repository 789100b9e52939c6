"""Command-line flags generated from a config dataclass, so a field, its default and its documentation are
written once (the dataclass) and the CLI follows: ``--reasoner-steps`` for ``reasoner_steps``, its type
from the annotation, its help from the attribute's docstring, its default from the dataclass.

A command names only what the dataclass cannot say: a flag spelled otherwise (``--trajectories`` for
``n_trajectories``), the choices of a string field, an argument group, and the fields it parses itself
(a dict of several flags, say).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import textwrap
from collections.abc import Iterable, Mapping
from typing import Any


def field_docs(cls: type) -> dict[str, str]:
    """Attribute docstrings of a dataclass (the string literal right after each field), by field name."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body  # the class
    docs: dict[str, str] = {}
    for node, after in zip(body, body[1:], strict=False):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(after, ast.Expr)
                and isinstance(after.value, ast.Constant) and isinstance(after.value.value, str)):
            docs[node.target.id] = " ".join(after.value.value.split()).replace("``", "")
    return docs


def flag_name(field: str) -> str:
    """``reasoner_steps`` -> ``--reasoner-steps``."""
    return "--" + field.replace("_", "-")


def _kind(annotation: Any) -> str:
    text = annotation.__name__ if isinstance(annotation, type) else str(annotation)  # int, or tuple[int, ...]
    text = text.replace(" ", "")
    if text in ("int", "float", "str", "bool"):
        return text
    if text.startswith("tuple[int"):
        return "ints"
    raise TypeError(f"config_cli: no flag type for a field annotated {annotation!r}; parse it in the command")


def add_config_flags(parser: argparse.ArgumentParser | argparse._ArgumentGroup, cls: type, defaults: Any,
                     fields: Iterable[str], *, flags: Mapping[str, str] | None = None,
                     choices: Mapping[str, Iterable[str]] | None = None,
                     defaults_of: Mapping[str, Any] | None = None) -> list[str]:
    """Add one flag per named field of ``cls`` to ``parser`` (its ``dest`` is the field name).

    Args:
        defaults: an instance whose values are the flags' defaults (``defaults_of`` overrides one; a None
            there leaves the flag unset, for a preset to fill in).
        flags: a field's flag when it is not ``--field-name``.
        choices: the allowed values of a field.

    Returns:
        The field names added, for ``values_from_args``.
    """
    docs, types = field_docs(cls), {f.name: f.type for f in dataclasses.fields(cls)}
    flags, choices, defaults_of = flags or {}, choices or {}, defaults_of or {}
    added = []
    for name in fields:
        if name not in types:
            raise KeyError(f"config_cli: {cls.__name__} has no field {name!r}")
        kind = _kind(types[name])
        default = defaults_of[name] if name in defaults_of else getattr(defaults, name)
        shown = getattr(defaults, name) if default is None else default
        if isinstance(shown, tuple):
            shown = " ".join(map(str, shown))
        help_text = (docs.get(name, "") + f" (default: {shown})").replace("%", "%%")
        options: dict[str, Any] = {"dest": name, "default": list(default) if isinstance(default, tuple) else default,
                                   "help": help_text}
        if kind == "bool":
            options["action"] = argparse.BooleanOptionalAction
        elif kind == "ints":
            options.update(type=int, nargs="+", metavar="N")
        else:
            options["type"] = {"int": int, "float": float, "str": str}[kind]
            options["metavar"] = {"int": "N", "float": "X", "str": "TEXT"}[kind]
        if name in choices:
            options["choices"] = list(choices[name])
            options.pop("metavar", None)
        parser.add_argument(flags.get(name, flag_name(name)), **options)
        added.append(name)
    return added


def values_from_args(args: argparse.Namespace, names: Iterable[str], fallback: Mapping[str, Any]) -> dict[str, Any]:
    """The parsed values of ``names``; one left unset (None) takes ``fallback[name]`` (a preset's value or
    the dataclass default), and a list becomes the tuple the dataclass holds."""
    out = {}
    for name in names:
        value = getattr(args, name)
        if value is None:
            value = fallback[name]
        out[name] = tuple(value) if isinstance(value, list) else value
    return out
