"""95 % intervals of SR over training seeds and tasks, and of the difference between two policies played on
the same tasks and seeds: a two-stage bootstrap that resamples the training seeds, then the tasks of each
category (with replacement), and takes the mean of the episodes drawn. The difference of two policies is
taken on the same draws (paired). Pure numpy over episodes.jsonl rows (``category``, ``task_id``, ``seed``,
``won``)."""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: Bootstrap draws and the generator seed: the same episodes always give the same interval.
DRAWS = 4000
SEED = 0


@dataclass(frozen=True)
class Interval:
    """A mean (in %) and its 95 % bootstrap interval."""

    mean: float
    low: float
    high: float

    def text(self, signed: bool = False) -> str:
        form = "{:+.1f}" if signed else "{:.1f}"
        return f"{form.format(self.mean)} [{form.format(self.low)}, {form.format(self.high)}]"

    @property
    def excludes_zero(self) -> bool:
        return self.low > 0 or self.high < 0


Outcomes = dict[str, dict[tuple[int, str], float]]  # category -> (training seed, task id) -> 1.0 won / 0.0


def read_outcomes(path: str | Path) -> Outcomes:
    """``episodes.jsonl`` -> every episode's success by category, training seed and task.

    Raises:
        ValueError: a line that is not an episode record (the path and line number named).
    """
    outcomes: Outcomes = {}
    for number, line in enumerate(Path(path).read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
            key = (int(record["seed"]), str(record["task_id"]))
            outcomes.setdefault(str(record["category"]), {})[key] = float(bool(record["won"]))
        except (ValueError, KeyError, TypeError) as error:
            raise ValueError(f"{path}:{number}: not an episode record ({error})") from None
    return outcomes


def _matrix(cells: Mapping[tuple[int, str], float], seeds: list[int], tasks: list[str]) -> np.ndarray:
    return np.array([[cells.get((s, t), np.nan) for t in tasks] for s in seeds], dtype=float)


def _draws(categories: Iterable[str], a: Outcomes, b: Outcomes | None, draws: int, seed: int) -> np.ndarray:
    """Per bootstrap draw, SR of ``a`` (minus ``b``'s on the same draw) over ``categories`` pooled, each
    category's tasks resampled within it."""
    rng = np.random.default_rng(seed)
    names = list(categories)
    keys = {c: set(a.get(c, {})) & (set(b.get(c, {})) if b is not None else set(a.get(c, {}))) for c in names}
    seeds = sorted({s for c in names for s, _ in keys[c]})
    if not seeds:
        raise ValueError(f"no episodes in common for {', '.join(names)}")
    mats = []
    for c in names:
        tasks = sorted({t for _, t in keys[c]})
        cells = {k: a[c][k] - (b[c][k] if b is not None else 0.0) for k in keys[c]}
        mats.append(_matrix(cells, seeds, tasks))
    out = np.empty(draws)
    for i in range(draws):
        pick_s = rng.integers(0, len(seeds), len(seeds))
        values = [m[np.ix_(pick_s, rng.integers(0, m.shape[1], m.shape[1]))] for m in mats if m.shape[1]]
        out[i] = np.nanmean(np.concatenate([v.ravel() for v in values]))
    return out


def _interval(point: float, draws: np.ndarray) -> Interval:
    low, high = np.nanpercentile(draws, [2.5, 97.5])
    return Interval(100.0 * point, 100.0 * float(low), 100.0 * float(high))


def _point(categories: Iterable[str], a: Outcomes, b: Outcomes | None) -> float:
    values = [a[c][k] - (b[c][k] if b is not None else 0.0) for c in categories for k in a.get(c, {})
              if b is None or k in b.get(c, {})]
    return float(np.mean(values)) if values else float("nan")


def sr_interval(outcomes: Outcomes, categories: Iterable[str], draws: int = DRAWS, seed: int = SEED) -> Interval:
    """SR over ``categories`` (pooled) with its 95 % interval over seeds and tasks."""
    names = list(categories)
    return _interval(_point(names, outcomes, None), _draws(names, outcomes, None, draws, seed))


def difference_interval(a: Outcomes, b: Outcomes, categories: Iterable[str], draws: int = DRAWS,
                        seed: int = SEED) -> Interval:
    """SR of ``a`` minus SR of ``b`` on the episodes both played (the same training seed and task), with
    its paired 95 % interval."""
    names = list(categories)
    return _interval(_point(names, a, b), _draws(names, a, b, draws, seed))
