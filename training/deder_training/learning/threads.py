"""How many torch CPU threads a job should use: ``auto`` takes the cores that are free right now.

On the 2-core development machine a 2-thread torch loop ran 5-20x slower when another process kept one
core busy (its OpenMP threads spin waiting for the one that is descheduled); with 1 thread it did not
(docs/RESULTS.md). ``auto`` therefore counts the cores this process may run on and subtracts the ones
that are busy now (sampled from /proc/stat over half a second; the 1-minute load average where there is
no /proc), never going below 1.
"""

from __future__ import annotations

import os
import time


def _cpu_times() -> tuple[int, int, int]:
    """(busy jiffies, total jiffies, cpu count) from /proc/stat's aggregate line."""
    with open("/proc/stat") as f:
        lines = f.read().splitlines()
    fields = [int(x) for x in lines[0].split()[1:]]
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)  # idle + iowait
    cpus = sum(1 for line in lines if line.startswith("cpu") and line[3:4].isdigit())
    return sum(fields) - idle, sum(fields), max(1, cpus)


def busy_cores(sample_s: float = 0.5) -> float | None:
    """How many cores' worth of work other processes are doing now (None without /proc/stat)."""
    try:
        busy0, total0, cpus = _cpu_times()
        time.sleep(sample_s)  # a measurement window, not a wait for a condition
        busy1, total1, _ = _cpu_times()
    except (OSError, ValueError, IndexError):
        return None
    if total1 <= total0:
        return None
    return cpus * (busy1 - busy0) / (total1 - total0)


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS reports one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def free_cores(load: float | None = None, cores: int | None = None) -> int:
    """Cores not kept busy by other work: ``cores`` minus the rounded busy cores (``load``; by default
    sampled now), at least 1."""
    cores = available_cores() if cores is None else cores
    if load is None:
        load = busy_cores()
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
