"""Declaring a node's parameters (from ``--params-file`` or ``-p``) and validating them, at start-up and on
every later set: ``declare_parameters`` in a constructor, ``declare_once`` inside a lifecycle transition
that may run again. Both register their checks through one helper, ``validate_sets``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult

from deder_ros_common.entry import StartupError
from deder_ros_common.param_spec import ParamSpec


def validate_sets(node: Any, specs: Mapping[str, ParamSpec], values: dict[str, Any]) -> None:
    """Check every later set of a parameter in ``specs`` with its validator (a failing value is refused
    with the reason), and copy accepted values into ``values``.

    ``specs`` is read at each set, so parameters added to it after this call are covered too.
    """

    def on_set(params: list[Any]) -> SetParametersResult:
        for param in params:
            spec = specs.get(param.name)
            error = spec.check(param.value) if spec else None
            if error:
                return SetParametersResult(successful=False, reason=f"{param.name}: {error}")
        return SetParametersResult(successful=True)

    def after_set(params: list[Any]) -> None:
        # The values dict is live: nodes read it per step, so accepted changes apply to the next step.
        values.update({p.name: p.value for p in params if p.name in specs})

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(after_set)


def _declare(node: Any, name: str, spec: ParamSpec) -> Any:
    descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    return node.declare_parameter(name, spec.default, descriptor).value


def _check(name: str, spec: ParamSpec, value: Any) -> None:
    error = spec.check(value)
    if error:
        raise StartupError(f"parameter {name!r}: {error}")


def declare_parameters(node: Any, specs: dict[str, ParamSpec], values: dict[str, Any] | None = None) -> dict[str, Any]:
    """Declare and validate parameters; later sets pass the same checks. Returns the live values dict.

    Raises:
        StartupError: a value given at start-up fails its check.
    """
    values = {} if values is None else values  # a second call adds to the same live dict
    for name, spec in specs.items():
        values[name] = _declare(node, name, spec)
        _check(name, spec, values[name])
    validate_sets(node, specs, values)
    return values


def declare_once(node: Any, specs: dict[str, ParamSpec], values: dict[str, Any]) -> dict[str, Any]:
    """Declare parameters inside a lifecycle transition and validate them: each one is declared the first
    time only (a configure after a cleanup, or after a failed configure, finds it declared and keeps its
    current value), the validating callbacks are registered once, then every value is checked.

    Raises:
        StartupError: a value fails its check (the parameter stays declared, so it can be set and the
            transition retried).
    """
    known: dict[str, ParamSpec] | None = getattr(node, "_deder_once_specs", None)
    if known is None:
        known = node._deder_once_specs = {}
        validate_sets(node, known, values)  # reads ``known`` at each set, so it covers what is added below
    for name, spec in specs.items():
        values[name] = node.get_parameter(name).value if node.has_parameter(name) else _declare(node, name, spec)
        known[name] = spec
    for name, spec in specs.items():
        _check(name, spec, values[name])
    return values
