"""What a node parameter is: ``ParamSpec`` (default, validator, description) and the validators the nodes
use. Plain data, no rclpy: pure modules (a node's parameter table) import it without a ROS graph."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: default, a validator returning an error text (or None), and a description."""

    default: Any
    check: Callable[[Any], str | None]
    description: str
    read_only: bool = False


def positive_int(value: Any) -> str | None:
    """Validator: an int >= 1."""
    ok = isinstance(value, int) and not isinstance(value, bool) and value >= 1
    return None if ok else f"expected an integer >= 1, got {value!r}"


def positive_float(value: Any) -> str | None:
    """Validator: a number > 0."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0
    return None if ok else f"expected a number > 0, got {value!r}"


def device_name(value: Any) -> str | None:
    """Validator: ``cpu``, ``cuda`` or ``cuda:<index>``."""
    ok = isinstance(value, str) and (value in ("cpu", "cuda") or (value.startswith("cuda:") and value[5:].isdigit()))
    return None if ok else f"expected 'cpu', 'cuda' or 'cuda:<n>', got {value!r}"


def boolean(value: Any) -> str | None:
    """Validator: a bool."""
    return None if isinstance(value, bool) else f"expected a bool, got {value!r}"

