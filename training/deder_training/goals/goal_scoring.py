"""Scoring goal readings against a split's labels: exact match over all slots, per-slot accuracy, exact
match per task type, and the confusions that cost most (``deder goals eval``, the training metrics)."""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

from deder_kg_node.goal_reader import SLOTS

from deder_training.goals.goal_rows import GoalRow

NO_READING = "(no goal)"


def _show(value) -> str:
    return "''" if value == "" else str(value)


def score(rows: Sequence[GoalRow], readings: Sequence[dict | None], top: int = 10) -> dict:
    """Metrics of ``readings`` (slot dicts, None for no reading) against ``rows``' labels, percentages.

    ``confusions``: the (slot, gold, read) pairs of the wrong slots, most frequent first, each with the
    exact matches it costs (annotations it is the only wrong slot of); an annotation read as no goal is one
    confusion (``goal``, its kind, ``(no goal)``)."""
    if len(rows) != len(readings):
        raise ValueError(f"{len(readings)} readings for {len(rows)} rows")
    n = len(rows)
    exact, right = 0, Counter()
    per_kind, per_kind_exact = Counter(), Counter()
    confusions: Counter = Counter()
    costs: Counter = Counter()
    for row, read in zip(rows, readings, strict=True):
        wrong = [s for s in SLOTS if read is None or read.get(s) != row.slots[s]]
        right.update(s for s in SLOTS if s not in wrong)
        per_kind[row.slots["kind"]] += 1
        if not wrong:
            exact += 1
            per_kind_exact[row.slots["kind"]] += 1
        if read is None:  # one confusion for the whole goal, not one per slot
            wrong = []
            confusions[("goal", row.slots["kind"], NO_READING)] += 1
            costs[("goal", row.slots["kind"], NO_READING)] += 1
        for s in wrong:
            pair = (s, _show(row.slots[s]), _show(read.get(s)))
            confusions[pair] += 1
            costs[pair] += len(wrong) == 1
    pct = lambda k, m: round(100.0 * k / m, 2) if m else 0.0  # noqa: E731
    return {
        "n": n,
        "exact_match": pct(exact, n),
        "slot_accuracy": {s: pct(right[s], n) for s in SLOTS},
        "no_reading": pct(sum(r is None for r in readings), n),
        "kind_exact_match": {k: {"n": per_kind[k], "exact_match": pct(per_kind_exact[k], per_kind[k])}
                             for k in sorted(per_kind)},
        "confusions": [{"slot": s, "gold": g, "read": r, "count": c, "costs_exact": costs[(s, g, r)]}
                       for (s, g, r), c in sorted(confusions.items(), key=lambda kv: (-kv[1], kv[0]))[:top]],
    }


def report_lines(metrics: dict, name: str) -> list[str]:
    """A few printable lines of ``score``'s metrics."""
    slots = "  ".join(f"{s} {metrics['slot_accuracy'][s]:.1f}" for s in SLOTS)
    lines = [f"{name}: {metrics['n']} annotations, exact match {metrics['exact_match']:.1f} %"
             + (f" ({metrics['no_reading']:.1f} % no goal read)" if metrics["no_reading"] else ""),
             f"  per slot %: {slots}"]
    if metrics["confusions"]:
        lines.append("  top confusions (slot: gold -> read, count, exact matches it alone costs):")
        lines += [f"    {c['slot']}: {c['gold']} -> {c['read']}  {c['count']}  {c['costs_exact']}"
                  for c in metrics["confusions"]]
    return lines


def write_predictions(path: Path, rows: Sequence[GoalRow], readings: Sequence[dict | None],
                      probs: Sequence[dict | None] | None = None) -> Path:
    """One JSON line per annotation: key, text, gold slots, read slots (null: none), probabilities."""
    with path.open("w") as f:
        for i, (row, read) in enumerate(zip(rows, readings, strict=True)):
            line = {"key": row.key, "text": row.text, "gold": row.slots, "read": read,
                    "probs": probs[i] if probs is not None else None}
            f.write(json.dumps(line, sort_keys=True) + "\n")
    return path
