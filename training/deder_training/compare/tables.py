"""``deder compare``'s outputs: one markdown table per paper table (SR / GC per category as mean ± std over
the training seeds, and the per-step inference time), the same as JSON with every row's config hash, and
a PNG bar chart of SR per table."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

from deder_training.compare.methods import TABLES
from deder_training.data.categories import CATEGORIES, LABELS

HEADERS = tuple(LABELS[c] for c in CATEGORIES)


def _cell(result: Mapping, metric: str) -> str:
    return f"{result[f'{metric}_mean']:.1f} ± {result[f'{metric}_std']:.1f}"


def table_rows(rows: Mapping[str, dict], table: str) -> list[dict]:
    """The rows of one paper table, in the harness's order."""
    return [row for row in rows.values() if table in row["tables"]]


def markdown(rows: Mapping[str, dict], table: str) -> str:
    """One table: a row per method, SR and GC per category, the per-step time (ms, median and mean of single steps)."""
    head = "| Method | " + " | ".join(f"{h} SR | {h} GC" for h in HEADERS) + " | ms / step, median | mean |"
    lines = [f"### {TABLES[table]}", "", head, "|" + "---|" * (3 + 2 * len(CATEGORIES))]
    for row in table_rows(rows, table):
        results = row["results"]
        cells = [f"{_cell(results[c], 'sr')} | {_cell(results[c], 'gc')}" if c in results else "– | –"
                 for c in CATEGORIES]
        label = row["label"] + (f" ({row['lm']}, {row['limit_per_category']} tasks per category)" if row.get("lm") else "")
        ms = row["inference_ms"]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {ms['median']:.1f} | {ms['mean']:.1f} |")
    members = table_rows(rows, table)
    seeds = sorted({s for row in members for s in row["seeds"]})
    limits = sorted({row.get("limit_per_category") for row in members if not row.get("lm")} - {None})
    lines += ["", f"Training seeds {seeds}; tasks per category {limits or 'all'} (0: all) unless a row says; "
              "ms / step: the median and the mean wall time of one act() (a planner that writes a whole plan at once "
              "is fast on most steps and slow on a few, so its mean is the fairer figure); "
              "each row's config hash is in compare.json."]
    return "\n".join(lines + games_markdown(members)) + "\n"


def games_columns(members: list[dict]) -> list[tuple[str, str]]:
    """``(split, evaluation name)`` of every games result the rows hold, in the order first met."""
    columns: dict[tuple[str, str], None] = {}
    for row in members:
        for split, played in row.get("games", {}).items():
            columns.update(dict.fromkeys((split, name) for name in played["results"]))
    return list(columns)


def games_markdown(members: list[dict]) -> list[str]:
    """The lines of the table's rows on the ALFWorld games (``deder compare --games``); none without games."""
    columns = games_columns(members)
    if not columns:
        return []
    lines = ["", "On real ALFWorld games (`--games`):", "",
             "| Method | " + " | ".join(f"{name} SR | {name} GC" for _, name in columns) + " |",
             "|" + "---|" * (1 + 2 * len(columns))]
    counts = set()
    for row in members:
        cells = []
        for split, name in columns:
            played = row.get("games", {}).get(split)
            result = played["results"].get(name) if played else None
            cells.append(f"{_cell(result, 'sr')} | {_cell(result, 'gc')}" if result else "– | –")
            if result:
                counts.add(f"{name}: {result['n_tasks']} games" + (" (a row's limit)" if played["limit"] else ""))
        lines.append(f"| {row['label']} | " + " | ".join(cells) + " |")
    lines += ["", "Games per column: " + "; ".join(sorted(counts)) + "."]
    return lines


def write_outputs(rows: Mapping[str, dict], out: Path) -> dict[str, Path]:
    """``<out>/table1.md`` ... (the tables that have rows), ``compare.json`` and ``compare.png``."""
    out.mkdir(parents=True, exist_ok=True)
    written = {}
    tables = [t for t in TABLES if table_rows(rows, t)]
    for table in tables:
        path = out / f"{table}.md"
        text = markdown(rows, table)
        if table == "attribution":  # its intervals need the rows' episodes (compare/attribution.py)
            from deder_training.compare.attribution import intervals_markdown

            text += intervals_markdown(rows, out)
        path.write_text(text)
        written[table] = path
    summary = {"tables": {t: [r["method"] for r in table_rows(rows, t)] for t in tables},
               "rows": {name: {k: row.get(k) for k in ("label", "config_sha256", "seeds", "results", "inference_ms",
                                                        "overrides", "view", "policy_of", "data_sha256", "lm",
                                                        "limit_per_category", "games")}
                        for name, row in rows.items()}}
    (out / "compare.json").write_text(json.dumps(summary, indent=2, sort_keys=True))
    written["json"] = out / "compare.json"
    written["png"] = plot(rows, tables, out / "compare.png")
    return written


def plot(rows: Mapping[str, dict], tables: list[str], path: Path) -> Path:
    """SR (mean ± std) per category, one panel per table, one bar group per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(tables), 1, figsize=(10, 3.2 * len(tables)), squeeze=False)
    for ax, table in zip(axes[:, 0], tables, strict=True):
        members = table_rows(rows, table)
        width = 0.8 / max(1, len(members))
        for j, row in enumerate(members):
            means = [row["results"].get(c, {}).get("sr_mean", 0.0) for c in CATEGORIES]
            stds = [row["results"].get(c, {}).get("sr_std", 0.0) for c in CATEGORIES]
            ax.bar([i + j * width for i in range(len(CATEGORIES))], means, width, yerr=stds, label=row["label"])
        ax.set_xticks([i + 0.4 - width / 2 for i in range(len(CATEGORIES))], HEADERS)
        ax.set_ylim(0, 100)
        ax.set_ylabel("SR (%)")
        ax.set_title(TABLES[table], fontsize=9)
        ax.legend(fontsize=6, ncol=4)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
