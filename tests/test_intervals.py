"""The 95 % intervals of SR over seeds and tasks and of paired differences (evaluation/intervals.py), and the
attribution table's interval section (compare/attribution.py)."""

from __future__ import annotations

import json
import random

import pytest

from deder_training.compare.attribution import intervals_markdown, row_episodes
from deder_training.evaluation.intervals import difference_interval, read_outcomes, sr_interval


def _write(path, rng, p_win, seeds=(0, 1, 2), tasks=30, categories=("train", "seen")):
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [json.dumps({"category": c, "task_id": f"t{t}", "seed": s, "won": rng.random() < p_win})
             for c in categories for s in seeds for t in range(tasks)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_interval_contains_the_mean_and_is_reproducible(tmp_path) -> None:
    outcomes = read_outcomes(_write(tmp_path / "a.jsonl", random.Random(1), 0.6))
    first = sr_interval(outcomes, ["train", "seen"])
    assert first == sr_interval(outcomes, ["train", "seen"])  # seeded bootstrap
    assert first.low < first.mean < first.high and first.high - first.low > 1.0
    wins = sum(outcomes["train"].values()) / len(outcomes["train"])
    assert sr_interval(outcomes, ["train"]).mean == pytest.approx(100 * wins)


def test_paired_difference_of_a_policy_with_itself_is_zero_and_a_clear_gap_excludes_zero(tmp_path) -> None:
    a = read_outcomes(_write(tmp_path / "a.jsonl", random.Random(2), 0.9))
    b = read_outcomes(_write(tmp_path / "b.jsonl", random.Random(3), 0.3))
    same = difference_interval(a, a, ["train", "seen"])
    assert (same.mean, same.low, same.high) == (0.0, 0.0, 0.0) and not same.excludes_zero
    gap = difference_interval(a, b, ["train", "seen"])
    assert gap.mean > 40 and gap.excludes_zero and gap.low > 0
    assert difference_interval(b, a, ["train", "seen"]).high < 0


def test_difference_is_taken_on_the_episodes_both_played(tmp_path) -> None:
    a = read_outcomes(_write(tmp_path / "a.jsonl", random.Random(4), 1.0, seeds=(0, 1)))
    b = read_outcomes(_write(tmp_path / "b.jsonl", random.Random(5), 0.0, seeds=(1, 2)))
    assert difference_interval(a, b, ["train"]).mean == 100.0  # only seed 1 is shared
    with pytest.raises(ValueError, match="no episodes in common"):
        difference_interval(a, read_outcomes(_write(tmp_path / "c.jsonl", random.Random(6), 0.5, seeds=(7,))), ["train"])


def test_a_malformed_episode_line_is_named(tmp_path) -> None:
    path = tmp_path / "bad.jsonl"
    path.write_text(json.dumps({"category": "train", "task_id": "t", "seed": 0, "won": True}) + "\n{\"seed\": 1}\n")
    with pytest.raises(ValueError, match=r"bad.jsonl:2: not an episode record"):
        read_outcomes(path)


def test_the_attribution_section_reports_rows_and_differences(tmp_path) -> None:
    rng = random.Random(7)
    _write(tmp_path / "rows" / "deder" / "eval" / "constrained" / "episodes.jsonl", rng, 0.95)
    _write(tmp_path / "rows" / "rules-only" / "eval" / "episodes.jsonl", rng, 0.5)
    _write(tmp_path / "rows" / "rules-only" / "games" / "valid_seen" / "episodes.jsonl", rng, 0.5,
           categories=("templated", "human"))
    rows = {name: {"label": label, "tables": ["attribution"]} for name, label in
            (("deder", "DeDer"), ("rules-only", "rules only"), ("table1-only", "X"))}
    rows["table1-only"]["tables"] = ["table1"]
    assert set(row_episodes(tmp_path, "rules-only")) == {"simulator", "valid_seen"}
    text = intervals_markdown(rows, tmp_path)
    assert "| DeDer |" in text and "| rules only |" in text and "| X |" not in text
    assert "deder − rules-only" in text and "(excludes 0)" in text
    assert "ALFWorld valid_seen games" in text and "| human | templated | all |" in text
