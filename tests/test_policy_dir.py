"""The one policy-directory contract: a DederPolicy directory (serving.json, kg_config.json, reasoner/,
planner/) resolves; what the pipeline exports resolves back to the KG config and serving it was given; an
old layout gets an error naming what to give instead."""

import json
import shutil

import pytest
from deder_kg_node.graph import KGConfig
from deder_msgs_py.serving import Serving, ServingError, read_serving

from deder_training.evaluation.policy_dir import export_policy, policy_parts, resolve, served


def _checkpoint(path):
    path.mkdir(parents=True)
    (path / "config.json").write_text("{}")


def test_an_export_round_trips_and_old_layouts_are_named(tmp_path) -> None:
    run = tmp_path / "run" / "seed3"
    for part in policy_parts(run, 0):
        _checkpoint(part)
    with pytest.raises(FileNotFoundError, match=r"one training seed of a pipeline run; its exported policy is .*seed3/policy"):
        resolve(run)

    wanted = KGConfig(encoder="lexical", top_k=5, pinned=("Task", "At"))
    serving = Serving(afford=False, num_beams=2, max_steps=30, seeds={"train": 3})
    policy = export_policy(run, wanted, serving)
    exported = resolve(policy)  # the DederPolicy directory the export wrote
    assert exported.kg_config == wanted and exported.root == policy.resolve()
    assert exported.serving == serving and exported.serving.seeds == {"train": 3}
    assert exported.reasoner_dir.resolve() == (run / "reasoner" / "final").resolve()
    with pytest.raises(FileNotFoundError, match=r"pipeline` output folder; give one seed's policy instead, e\.g\. .*seed3/policy"):
        resolve(tmp_path / "run")

    bare = tmp_path / "bare"  # checkpoints without serving.json and kg_config.json: the way to get one is named
    for part in ("reasoner", "planner"):
        _checkpoint(bare / part)
    with pytest.raises(FileNotFoundError, match=r"without serving\.json and kg_config\.json .*deder serving init"):
        resolve(bare)
    with pytest.raises(FileNotFoundError, match="not a DederPolicy directory"):
        resolve(tmp_path / "nothing")
    (policy / "kg_config.json").write_text('{"encoder": "lexical", "colour": 1}')
    with pytest.raises(ValueError, match="unknown KGConfig fields"):
        resolve(policy)


def test_overrides_apply_over_serving_json_and_say_what_changed(tmp_path) -> None:
    run = tmp_path / "seed0"
    for part in policy_parts(run, 0):
        _checkpoint(part)
    policy = export_policy(run, KGConfig(), Serving())
    parts, serving, changed = served(policy, {"constrained": False, "guard": True, "max_steps": None})
    assert serving.constrained is False and serving.guard is True and serving.max_steps == 50
    assert changed == {"constrained": False}  # guard=True is the file's value, None keeps the file's
    assert parts.serving.constrained is True  # the file itself is untouched
    with pytest.raises(ServingError, match="unknown serving keys"):
        served(policy, {"beams": 2})
    with pytest.raises(ServingError, match="'max_steps' must be a positive integer"):
        served(policy, {"max_steps": 0})


@pytest.mark.parametrize(("text", "message"), [
    ("{not json", "not valid JSON"),
    ('{"format": "deder-serving/0"}', "'format' must be"),
    ('{"format": "deder-serving/1", "constrained": "yes"}', "'constrained' must be true or false"),
    ('{"format": "deder-serving/1", "grammar": true}', r"unknown keys \['grammar'\]"),
    ('{"format": "deder-serving/1", "executor": "psychic"}', "'executor' must be one of"),
])
def test_a_corrupt_serving_json_is_one_clear_error_naming_the_file(tmp_path, text, message) -> None:
    (tmp_path / "serving.json").write_text(text)
    with pytest.raises(ServingError, match=message) as err:
        read_serving(tmp_path)
    assert str(tmp_path / "serving.json") in str(err.value)


def test_serving_json_round_trips_and_fills_defaults(tmp_path) -> None:
    from deder_msgs_py.serving import write_serving

    write_serving(tmp_path, Serving(guard=False, seeds={"data": 1, "train": 0, "eval": [0]}))
    data = json.loads((tmp_path / "serving.json").read_text())
    assert data["format"] == "deder-serving/1" and data["guard"] is False and data["constrained"] is True
    (tmp_path / "serving.json").write_text('{"format": "deder-serving/1", "afford": false}')
    assert read_serving(tmp_path) == Serving(afford=False)  # every key left out is the scored default
    shutil.rmtree(tmp_path)
