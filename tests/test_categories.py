"""The four evaluation categories are built exactly as the paper defines them."""

import json

import pytest

from deder_training.data.categories import (
    CategoryConfig,
    build_and_save,
    build_categories,
    load_categories,
    relevant_ids,
)
from deder_training.data.expert_dataset import HOLDOUT_SCENES, build_expert_dataset
from deder_training.data.task_io import read_tasks

SIZES = {"train": 14, "seen": 21, "unseen_spatial": 21, "unseen_environment": 7}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    jsonl = build_expert_dataset(root / "expert", n_trajectories=14, seed=2)
    out = build_and_save(root / "categories", jsonl, sizes=SIZES, seed=2)
    return read_tasks(jsonl.parent / "tasks.jsonl"), load_categories(out), out


def parents(task):
    return {o.object_id: o.parent for o in task.objects if not o.is_receptacle}


def test_sizes_and_manifest(built):
    train_tasks, cats, out = built
    assert {k: len(v) for k, v in cats.items()} == SIZES
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["sizes"] == SIZES and set(manifest["sha256"]) == set(SIZES)


def test_train_is_identical_to_the_expert_data(built):
    train_tasks, cats, _ = built
    assert cats["train"] == train_tasks[:14]


def test_seen_keeps_task_relevant_placements_and_moves_the_rest(built):
    train_tasks, cats, _ = built
    by_id = {t.task_id: t for t in train_tasks}
    moved_any = 0
    for task in cats["seen"]:
        base = by_id[task.extra["base_task"]]
        assert (task.goal, task.description, task.scene) == (base.goal, base.description, base.scene)
        keep = relevant_ids(base)
        assert keep, task.task_id
        before, after = parents(base), parents(task)
        assert {i: after[i] for i in keep} == {i: before[i] for i in keep}
        moved_any += sum(after[i] != before[i] for i in before if i not in keep)
    assert moved_any > len(cats["seen"])  # task-irrelevant objects really were re-placed


def test_unseen_spatial_is_new_and_fully_replaced(built):
    train_tasks, cats, _ = built
    known = {(t.scene, t.goal, t.description) for t in train_tasks}
    train_scenes = {t.scene for t in train_tasks}
    for task in cats["unseen_spatial"]:
        assert (task.scene, task.goal, task.description) not in known
        assert task.scene in train_scenes


def test_unseen_environment_uses_only_held_out_scenes(built):
    train_tasks, cats, _ = built
    scenes = {t.scene for t in cats["unseen_environment"]}
    assert scenes <= set(HOLDOUT_SCENES)
    assert not scenes & {t.scene for t in train_tasks}


def test_config_validation(built):
    train_tasks, _, _ = built
    with pytest.raises(ValueError, match="unknown categories"):
        CategoryConfig(train_tasks, sizes={"test": 3})
    with pytest.raises(ValueError, match="non-negative"):
        CategoryConfig(train_tasks, sizes={"seen": -1})
    with pytest.raises(ValueError, match="held-out scenes"):
        CategoryConfig(train_tasks, holdout_scenes=(train_tasks[0].scene,))
    assert build_categories(CategoryConfig(train_tasks, sizes={"seen": 0, "unseen_spatial": 0,
                                                                "unseen_environment": 0}))["seen"] == []


def test_tasks_round_trip_through_json(tmp_path):
    from pathlib import Path

    from deder_training.data.expert_dataset import run_expert_episode
    from deder_training.data.task_io import write_tasks
    from deder_training.sim.procgen import generate_tasks

    tasks = generate_tasks(7, seed=9)
    games = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "alfworld" / "json_2.1.1" / "valid_seen"
    if games.exists():
        from deder_training.sim.alfworld_games import load_game

        tasks.append(load_game(sorted(games.glob("pick_cool*/*/game.tw-pddl"))[0]))
    write_tasks(tmp_path / "t.jsonl", tasks)
    back = read_tasks(tmp_path / "t.jsonl")
    assert [t.task_id for t in back] == [t.task_id for t in tasks]
    for a, b in zip(tasks, back, strict=True):
        assert a.objects == b.objects and a.goal == b.goal
        assert [r["observation"] for r in run_expert_episode(a).rows] == \
            [r["observation"] for r in run_expert_episode(b).rows]
    (tmp_path / "bad.jsonl").write_text('{"task_id": "x"}\n')
    with pytest.raises(ValueError, match="bad.jsonl:1"):
        read_tasks(tmp_path / "bad.jsonl")
