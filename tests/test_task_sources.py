"""``--tasks alfred:DIR``: D_exp from real ALFRED trials with their human task descriptions."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from deder_training.data.task_sources import alfred_tasks, parse_task_source, with_human_descriptions

TRAIN = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "alfred" / "json_2.1.0" / "train"
needs_data = pytest.mark.skipif(not TRAIN.is_dir(), reason="shared ALFRED data not present")


def test_parse_task_source():
    assert parse_task_source("procgen") == ("procgen", None)
    assert parse_task_source("alfred:/x/train") == ("alfred", Path("/x/train"))
    for bad in ("alfred:", "alfworld:/x", "procgen:x", "nonsense"):
        with pytest.raises(ValueError, match="procgen' or 'alfred:DIR'"):
            parse_task_source(bad)


def test_missing_or_empty_folder_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        alfred_tasks(tmp_path / "nope", 3, progress=False)
    with pytest.raises(FileNotFoundError, match="traj_data.json"):
        alfred_tasks(tmp_path, 3, progress=False)


@needs_data
def test_alfred_trials_become_tasks_with_their_human_descriptions():
    tasks, counts = alfred_tasks(TRAIN, 4, seed=0, human_per_task=2, progress=False)
    assert counts["kept"] == 4 and counts["read"] >= 4
    templated = [t for t in tasks if "#human" not in t.task_id]
    assert len(templated) == 4 and len(tasks) <= 4 * 3
    for t in templated:
        data = json.loads(Path(t.extra["path"]).read_text())
        human = [a["task_desc"].strip() for a in data["turk_annotations"]["anns"]]
        variants = [v for v in tasks if v.task_id.startswith(t.task_id + "#human")]
        assert variants and all(v.description in human for v in variants)
        assert all(v.goal == t.goal and v.objects == t.objects for v in variants)  # same goal and state
    # The same seed draws the same trials; another seed others.
    again, _ = alfred_tasks(TRAIN, 4, seed=0, human_per_task=2, progress=False)
    other, _ = alfred_tasks(TRAIN, 4, seed=1, human_per_task=2, progress=False)
    assert [t.task_id for t in again] == [t.task_id for t in tasks]
    assert {t.task_id for t in other} != {t.task_id for t in tasks}


def test_human_descriptions_take_turns_across_trials():
    from dataclasses import replace

    from deder_training.data.expert_dataset import solvable_tasks

    base = replace(solvable_tasks(1, seed=0)[0][0], annotations=("a one.", "a two.", "a three."))
    assert [t.description for t in with_human_descriptions(base, 1, 0)][1:] == ["a one."]
    assert [t.description for t in with_human_descriptions(base, 2, 2)][1:] == ["a three.", "a one."]
    assert len(with_human_descriptions(replace(base, annotations=()), 2, 0)) == 1


@needs_data
def test_deder_data_build_tasks_alfred_writes_d_exp_with_human_descriptions(tmp_path):
    deder = Path(sys.executable).parent / "deder"
    proc = subprocess.run([str(deder), "data", "build", "--out", str(tmp_path), "--tasks", f"alfred:{TRAIN}",
                           "--n", "3", "--no-categories"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = [json.loads(line) for line in (tmp_path / "expert" / "expert.jsonl").read_text().splitlines()]
    by_episode = {}
    for r in rows:
        by_episode.setdefault(r["episode"], []).append(r)
    assert len(by_episode) == 6  # 3 trials x (templated + 1 human)
    human = [eps for eps in by_episode.values() if "#human" in eps[0]["task_id"]]
    assert len(human) == 3
    templated = {eps[0]["task_id"]: eps[0]["task"] for eps in by_episode.values() if "#human" not in eps[0]["task_id"]}
    for eps in human:
        assert eps[-1]["plan"] == "End" and f"Your task is to: {eps[0]['task']}" in eps[0]["observation"]
        # the oracle's goal is the trial's templated goal, not the annotator's words
        own = templated[eps[0]["task_id"].split("#human")[0]]
        assert {r["oracle"]["goal_text"] for r in eps} == {own.rstrip(".")} != {eps[0]["task"].rstrip(".")}
    assert all(r["oracle"]["goal_text"] == r["task"].rstrip(".") for eps in by_episode.values() for r in eps
               if "#human" not in r["task_id"])
    manifest = json.loads((tmp_path / "expert" / "manifest.json").read_text())
    assert manifest["config"]["source"] == "alfred"
    bad = subprocess.run([str(deder), "data", "build", "--out", str(tmp_path), "--tasks", "alfred:/no/such"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "error: ALFRED folder not found" in bad.stdout and "Traceback" not in bad.stderr
