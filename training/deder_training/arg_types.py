"""argparse value types shared by the ``deder`` subcommands: a nonsense value (``--max-steps 0``,
``--limit -5``, ``--seeds 0 0``) is refused with argparse's one error line and exit 2, before any work."""

from __future__ import annotations

import argparse
from collections.abc import Sequence


def positive_int(text: str) -> int:
    """An int >= 1."""
    value = _int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def non_negative_int(text: str) -> int:
    """An int >= 0 (0 usually means "none" or "all"; the flag's help says which)."""
    value = _int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}")
    return value


def on_off(value: str) -> bool:
    """``on`` / ``off`` (a serving switch's flag, ``--guard off``)."""
    if value not in ("on", "off"):
        raise argparse.ArgumentTypeError(f"expected on or off, got {value!r}")
    return value == "on"


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def distinct(values: Sequence[int], flag: str) -> list[int]:
    """``values`` unchanged, or a ValueError when one repeats (repeated seeds would report a fake spread)."""
    repeated = sorted({v for v in values if list(values).count(v) > 1})
    if repeated:
        raise ValueError(f"{flag} must name distinct values; {repeated} repeated in {list(values)}")
    return list(values)
