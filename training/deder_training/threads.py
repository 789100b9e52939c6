"""How many torch CPU threads a job should use: ``auto`` takes the cores that are free right now.

On the 2-core development machine a 2-thread torch loop ran 5-20x slower when another process kept one
core busy (its OpenMP threads spin waiting for the one that is descheduled); with 1 thread it did not
(docs/RESULTS.md). ``auto`` therefore counts the cores this process may run on and subtracts the ones the
1-minute load average says are busy, never going below 1.
"""

from __future__ import annotations

import os


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS reports one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def free_cores(load: float | None = None, cores: int | None = None) -> int:
    """Cores not kept busy by other work: ``cores`` minus the rounded 1-minute load, at least 1."""
    cores = available_cores() if cores is None else cores
    if load is None:
        try:
            load = os.getloadavg()[0]
        except (AttributeError, OSError):
            return 1  # no load figure: one thread is the safe choice
    return max(1, min(cores, cores - int(round(load))))


def resolve_threads(value: int | str) -> int:
    """``auto`` -> free_cores(); a positive int -> itself; anything else is a ValueError."""
    if value == "auto":
        return free_cores()
    if isinstance(value, str) and value.isdigit():
        value = int(value)
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise ValueError(f"threads must be a positive integer or 'auto', got {value!r}")
    return value
