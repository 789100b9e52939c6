"""Evaluation on the real ALFWorld valid_seen games: the expert solves all solvable ones with either
kind of task description; human annotations really replace the templated goal."""

from pathlib import Path

import pytest

from deder_training.evaluation import make_policy_factory
from deder_training.games_eval import evaluate_games, with_description
from deder_training.sim.alfworld_games import load_split

SPLIT = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "alfworld" / "json_2.1.1" / "valid_seen"
needs_data = pytest.mark.skipif(not SPLIT.is_dir(), reason="needs ../shared/data")


@needs_data
def test_expert_solves_every_solvable_valid_seen_game_with_both_descriptions(tmp_path):
    report = evaluate_games(make_policy_factory("expert"), SPLIT, tmp_path, max_steps=50)
    assert report["config"]["n_games"] == 140
    for name, result in report["results"].items():
        assert result["sr_mean"] == 100.0, name
    assert (tmp_path / "results.json").exists()


@needs_data
def test_human_descriptions_replace_the_templated_goal():
    tasks, _ = load_split(SPLIT)
    human = with_description(tasks[:20], "human")
    changed = [h for t, h in zip(tasks[:20], human) if h.description != t.description]
    assert len(changed) >= 15
    assert all(h.description in t.annotations for t, h in zip(tasks[:20], human) if h in changed)
    with pytest.raises(ValueError, match="description kind"):
        with_description(tasks[:1], "poetry")
