"""Attribute docstrings of a dataclass (the string literal right after each field): the one place a field is
documented, read by the CLI's generated flags (deder_training.config_cli) and the nodes' parameter
descriptions (deder_ros_common.serving_params). Plain logic, standard library only."""

from __future__ import annotations

import ast
import functools
import inspect
import textwrap


@functools.cache  # read once per class: every `deder` call builds every command's flags
def field_docs(cls: type) -> dict[str, str]:
    """The attribute docstrings of the dataclass ``cls`` by field name, whitespace folded and ``````
    dropped; {} when its source cannot be read (a byte-compiled-only install)."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError):
        return {}
    body = tree.body[0].body  # the class
    docs: dict[str, str] = {}
    for node, after in zip(body, body[1:], strict=False):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(after, ast.Expr)
                and isinstance(after.value, ast.Constant) and isinstance(after.value.value, str)):
            docs[node.target.id] = " ".join(after.value.value.split()).replace("``", "")
    return docs
