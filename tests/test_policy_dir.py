"""The one policy-directory contract: every layout resolves to the same parts, and what the pipeline
exports resolves back to the KG config it was given."""

import json

import pytest
from deder_kg_node.graph import KGConfig

from deder_training.evaluation.policy_dir import export_policy, policy_parts, resolve


def _checkpoint(path):
    path.mkdir(parents=True)
    (path / "config.json").write_text("{}")


def test_every_layout_resolves_and_an_export_round_trips(tmp_path) -> None:
    run = tmp_path / "run" / "seed3"
    for part in policy_parts(run, 0):
        _checkpoint(part)
    (run / "reasoner" / "stage.json").write_text(json.dumps({"config": {"kg": {"encoder": "lexical", "top_k": 9}}}))
    seed = resolve(run)  # one seed of a run: the KG config its reasoner stage was trained with
    assert seed.kg_config == KGConfig(encoder="lexical", top_k=9) and seed.kg_dir is None
    assert seed.reasoner_dir == (run / "reasoner" / "final").resolve()

    wanted = KGConfig(encoder="lexical", top_k=5, pinned=("Task", "At"))
    policy = export_policy(run, wanted)
    exported = resolve(policy)  # the DederPolicy directory the export wrote
    assert exported.kg_config == wanted and exported.kg_dir == policy.resolve()
    assert exported.reasoner_dir.resolve() == (run / "reasoner" / "final").resolve()
    assert resolve(tmp_path / "run").kg_dir == policy.resolve()  # the run's output folder: its first seed

    bare = tmp_path / "bare"
    for part in ("reasoner", "planner"):
        _checkpoint(bare / part)
    assert resolve(bare).kg_config == KGConfig()  # checkpoints without a KG config: the defaults

    with pytest.raises(FileNotFoundError, match="not a DederPolicy directory"):
        resolve(tmp_path / "nothing")
    (policy / "kg_config.json").write_text('{"encoder": "lexical", "colour": 1}')
    with pytest.raises(ValueError, match="unknown KGConfig fields"):
        resolve(policy)
