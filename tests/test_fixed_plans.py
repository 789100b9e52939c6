"""Behaviour unchanged across moves: a fixed set of episodes (procedural tasks, and ALFWorld valid_train
games with their templated and human descriptions) played by a tiny seeded policy in the scored
configuration and by the expert issues exactly the plans recorded in ``data/fixed_plans.json``.

The file was written by ``fixed_plans()`` on the tree before the serving contract and the task package
(dd244a7); it changes only with a deliberate change of behaviour (``python tests/test_fixed_plans.py``
rewrites it; say why in the commit). Rewritten on 3021ee9 for the oneDNN matmuls and GPT-2's one-kernel
gelu (session 34): two of the 34 episodes' untrained-model argmaxes flipped, at steps 17 and 16 of 20."""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
GOLDEN = HERE / "data" / "fixed_plans.json"
GAMES = HERE.parents[1] / "shared" / "data" / "alfworld" / "json_2.1.1" / "valid_train"  # a dev split


def fixed_plans(scratch: Path) -> dict[str, list[list[str]]]:
    """{episode set: the plans of each episode, in order}."""
    import torch

    sys.path.insert(0, str(HERE / "ros"))
    from ros_harness import build_tiny_checkpoint

    from deder_training.evaluation.games_eval import with_description
    from deder_training.evaluation.harness import checkpoint_factory, evaluate, make_policy_factory, spread_subset
    from deder_training.sim.alfworld_games import load_split
    from deder_training.sim.procgen import generate_tasks

    torch.set_num_threads(1)
    root = build_tiny_checkpoint(scratch / "policy", seed=0)
    from deder_training.evaluation.policy_dir import resolve

    kg = resolve(root).kg_config
    tiny = checkpoint_factory(root / "reasoner", root / "planner", kg, constrained=True, afford=True)
    expert = make_policy_factory("expert")
    tasks = generate_tasks(8, seed=5)
    games = spread_subset(load_split(GAMES)[0], 6)
    plays = {"procgen tiny": (tiny, tasks), "procgen expert": (expert, tasks),
             "games templated tiny": (tiny, with_description(games, "templated")),
             "games human tiny": (tiny, with_description(games, "human")),
             "games human expert": (expert, with_description(games, "human"))}
    return {name: [e.plans for e in evaluate(factory, episodes, seeds=[0], max_steps=20, executor="oracle").episodes]
            for name, (factory, episodes) in plays.items()}


@pytest.mark.slow
@pytest.mark.skipif(not GAMES.is_dir(), reason=f"{GAMES} is not here (../shared/data)")
def test_the_fixed_episodes_issue_the_recorded_plans(tmp_path: Path) -> None:
    expected = json.loads(GOLDEN.read_text())
    played = fixed_plans(tmp_path)
    assert sorted(played) == sorted(expected)
    for name, plans in expected.items():
        assert played[name] == plans, name
    assert sum(len(p) for p in expected["games human tiny"]) > 6  # the episodes do play


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as scratch:
        plans = fixed_plans(Path(scratch))
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(json.dumps(plans, indent=1) + "\n")
    print(f"wrote {GOLDEN}: {sum(len(v) for v in plans.values())} episodes")
