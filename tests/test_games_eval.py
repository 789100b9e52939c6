"""Evaluation on the real ALFWorld valid_seen games: the expert solves all solvable ones with either
kind of task description; human annotations really replace the templated goal."""

from pathlib import Path

import pytest

from deder_training.evaluation.games_eval import evaluate_games, with_description
from deder_training.evaluation.harness import make_policy_factory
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
    changed = [h for t, h in zip(tasks[:20], human, strict=False) if h.description != t.description]
    assert len(changed) >= 15
    assert all(h.description in t.annotations for t, h in zip(tasks[:20], human, strict=False) if h in changed)
    with pytest.raises(ValueError, match="description kind"):
        with_description(tasks[:1], "poetry")


@needs_data
def test_malformed_and_unbuildable_games_are_rejected_with_their_reason_and_the_rest_runs(tmp_path):
    """One unreadable or malformed game (binary, wrong JSON types, null fields) or one whose world cannot be
    built (an object starts in a receptacle the problem does not list) is rejected and counted; the rest of
    the split is evaluated, on every path (the loader checks buildability, so lockstep never meets it)."""
    import json
    import re
    import shutil

    from deder_training.sim.alfworld_games import TaskRejected, load_game

    def loads(game) -> bool:
        try:
            return bool(load_game(game))
        except TaskRejected:
            return False

    games = [g for g in sorted(SPLIT.glob("*/*/game.tw-pddl"))[:20] if loads(g)][:6]
    assert len(games) == 6
    split = tmp_path / "split"
    dirs = []
    for i, game in enumerate(games):
        target = split / f"task{i}" / "trial"
        shutil.copytree(game.parent, target)
        dirs.append(target)
    (dirs[0] / "game.tw-pddl").write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe binary")
    (dirs[1] / "traj_data.json").write_text("[1, 2, 3]")
    game = json.loads((dirs[2] / "game.tw-pddl").read_text())
    game["pddl_problem"] = None
    (dirs[2] / "game.tw-pddl").write_text(json.dumps(game))
    traj = json.loads((dirs[3] / "traj_data.json").read_text())
    traj["turk_annotations"], traj["scene"], traj["plan"] = None, None, {"high_pddl": [None]}
    (dirs[3] / "traj_data.json").write_text(json.dumps(traj))
    game = json.loads((dirs[4] / "game.tw-pddl").read_text())
    game["pddl_problem"], n = re.subn(r"\(inReceptacle (\S+) (\S+)\)", r"(inReceptacle \1 Ghost_bar_1)",
                                      game["pddl_problem"], count=1)
    assert n == 1
    (dirs[4] / "game.tw-pddl").write_text(json.dumps(game))

    tasks, rejected = load_split(split)
    reasons = " | ".join(rejected)
    assert sum(rejected.values()) == 5 and len(tasks) == 1, rejected
    assert "cannot read" in reasons and "expected a JSON object" in reasons and "no pddl_problem text" in reasons
    assert "malformed game fields" in reasons and "initial state cannot be built" in reasons and "Ghost_bar_1" in reasons
    report = evaluate_games(make_policy_factory("expert"), split, tmp_path / "out", descriptions=("templated",))
    assert report["config"]["n_games"] == 1 and sum(report["config"]["rejected"].values()) == 5
    assert [r["sr_mean"] for r in report["results"].values()] == [100.0]
