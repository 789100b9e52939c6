"""The attribution table's intervals (docs/rules.md): every attribution row's SR with a 95 % interval over
training seeds and tasks, and the paired differences that say what the learned policy adds over the rules
(``deder`` − ``rules-only``) and what the rules add over the model (``deder`` − ``deder-no-rules``), on the
simulator's categories and on each games split a row played (evaluation/intervals.py)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from deder_training.data.categories import CATEGORIES, LABELS
from deder_training.evaluation.intervals import Outcomes, difference_interval, read_outcomes, sr_interval

#: ``(a, b)``: the differences reported, a's SR minus b's, where both rows ran.
DIFFERENCES = (("deder", "rules-only"), ("deder", "deder-no-rules"), ("deder-no-rules", "deder-no-rules-free"),
               ("deder-afford", "deder-no-rules"), ("end2end", "rules-only"), ("saycan-rules", "rules-only"),
               ("saycan-rules", "saycan"))


def row_episodes(out: Path, name: str) -> dict[str, Path]:
    """Where row ``name`` of the harness at ``out`` wrote its episodes: ``{"simulator": path, <games
    split>: path, ...}`` for the files that exist (the pipeline's rows evaluate under ``eval/constrained``)."""
    row_dir = Path(out) / "rows" / name
    found = {}
    for candidate in (row_dir / "eval" / "constrained" / "episodes.jsonl", row_dir / "eval" / "episodes.jsonl"):
        if candidate.is_file():
            found["simulator"] = candidate
            break
    for path in sorted((row_dir / "games").glob("*/episodes.jsonl")):
        found[path.parent.name] = path
    return found


def _sections(outcomes: Mapping[str, Mapping[str, Outcomes]]) -> list[tuple[str, str, list[str], list[str]]]:
    """``(source, title, categories, labels)`` of every source some row has: the simulator's four categories, then
    each games split's descriptions."""
    sections = []
    sources = sorted({s for per_row in outcomes.values() for s in per_row}, key=lambda s: (s != "simulator", s))
    for source in sources:
        if source == "simulator":
            sections.append((source, "simulator categories", list(CATEGORIES), [LABELS[c] for c in CATEGORIES]))
        else:
            kinds = sorted({c for per_row in outcomes.values() for c in per_row.get(source, {})})
            sections.append((source, f"ALFWorld {source} games", kinds, kinds))
    return sections


def intervals_markdown(rows: Mapping[str, dict], out: Path) -> str:
    """The lines under the attribution table: SR [95 % interval] per row and source, and the differences."""
    members = [name for name, row in rows.items() if "attribution" in row["tables"]]
    outcomes = {name: {source: read_outcomes(path) for source, path in row_episodes(out, name).items()}
                for name in members}
    lines = ["", "SR with a 95 % interval (a bootstrap over training seeds, then tasks; `all`: the categories "
             "pooled, tasks resampled within each):"]
    for source, title, categories, labels in _sections(outcomes):
        have = [n for n in members if outcomes[n].get(source)]
        lines += ["", f"{title}:", "", "| Method | " + " | ".join(labels) + " | all |", "|" + "---|" * (2 + len(labels))]
        for name in have:
            got = outcomes[name][source]
            cells = [sr_interval(got, [c]).text() if got.get(c) else "–" for c in categories]
            lines.append(f"| {rows[name]['label']} | " + " | ".join(cells) + f" | {sr_interval(got, categories).text()} |")
        diffs = [(a, b) for a, b in DIFFERENCES if a in have and b in have]
        if diffs:
            lines += ["", "| Difference (paired) | " + " | ".join(labels) + " | all |", "|" + "---|" * (2 + len(labels))]
            for a, b in diffs:
                x, y = outcomes[a][source], outcomes[b][source]
                cells = [difference_interval(x, y, [c]).text(signed=True) if x.get(c) and y.get(c) else "–"
                         for c in categories]
                total = difference_interval(x, y, categories)
                mark = " (excludes 0)" if total.excludes_zero else ""
                lines.append(f"| {a} − {b} | " + " | ".join(cells) + f" | {total.text(signed=True)}{mark} |")
    return "\n".join(lines) + "\n"

