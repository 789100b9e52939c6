"""deder compare's ZSP and LLM-Planner rows on a tiny budget: SmolLM2 plays one task per category of the
first trained row, with in-context examples from that row's D_exp, and the rows name their LM."""

from __future__ import annotations

import json

import pytest
import torch
from test_compare import TINY

from deder_training.commands.compare_command import base_config
from deder_training.compare import methods, row_harness, tables


@pytest.mark.slow
def test_zsp_and_llm_planner_rows_run_on_a_tiny_budget(tmp_path) -> None:
    from deder_training.data.categories import load_categories
    from deder_training.evaluation.harness import category_hash, spread_subset

    torch.set_num_threads(1)
    rows = methods.select(["zsp", "llm-planner"], [])
    assert [m.name for m in rows] == ["deder", "zsp", "llm-planner"]  # they play deder's tasks
    recipe = {**TINY, "max_steps": 1}  # an LM step costs seconds here: one step per episode
    done = row_harness.run_rows(rows, base_config("default", recipe, [0]), tmp_path, timing_tasks=1,
                                lm=row_harness.LMSettings(limit=1))
    deder_tasks = load_categories(tmp_path / "rows" / "deder" / "categories")
    for name in ("zsp", "llm-planner"):
        row = done[name]
        assert row["lm"].startswith("SmolLM2") and row["limit_per_category"] == 1
        assert row["data_sha256"] == {c: category_hash(spread_subset(t, 1)) for c, t in deder_tasks.items()}
        assert all(r["n_tasks"] == 1 for r in row["results"].values())
        episodes = [json.loads(line) for line in (tmp_path / "rows" / name / "eval" / "episodes.jsonl").open()]
        assert len(episodes) == 4 and all(e["policy_errors"] == 0 and e["plans"] for e in episodes)
        assert row["inference_ms"]["steps"] > 0
        assert json.loads((tmp_path / "rows" / name / "row.json").read_text())["lm"] == row["lm"]
    table1 = tables.write_outputs(done, tmp_path)["table1"].read_text()
    assert "ZSP (SmolLM2" in table1 and "LLM-Planner (SmolLM2" in table1
