"""Both inference matmul paths, oneDNN on packed weights and the dense F.linear one, give the same
rationales and plans: the speed-up (deder_pretrained.packed_linear) changes no decision of the policy."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "ros"))  # the graph tests' tiny checkpoint
torch = pytest.importorskip("torch")

from ros_harness import build_tiny_checkpoint  # noqa: E402

from deder_pretrained import packed_linear  # noqa: E402
from deder_training.evaluation.harness import evaluate, make_policy_factory  # noqa: E402
from deder_training.sim.procgen import generate_tasks  # noqa: E402

pytestmark = pytest.mark.skipif(not packed_linear.onednn_enabled(), reason="no oneDNN on this CPU build")


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    # Scrambled random models: rationales run to their budget, the hardest case for equal tokens
    # (no trained margin between the first and second token).
    return build_tiny_checkpoint(tmp_path_factory.mktemp("paths") / "policy", max_new_tokens=12)


def _plans(checkpoint: Path, monkeypatch, enabled: str) -> list[list[str]]:
    monkeypatch.setenv("DEDER_ONEDNN", enabled)
    result = evaluate(make_policy_factory(str(checkpoint)), generate_tasks(6, seed=11), seeds=[0], max_steps=6)
    return [e.plans for e in result.episodes]


def test_the_same_plans_on_a_fixed_set_of_episodes(checkpoint, monkeypatch) -> None:
    """oneDNN on packed weights, plain F.linear, and HF's own decoder and GPT-2 modules (the reference
    loops of deder_reasoner_node.decoding and beam_search): one set of plans, episode by episode."""
    from deder_reasoner_node.decoding import greedy_decode

    from deder_planner_node import fast_gpt2
    from deder_reasoner_node import modeling_reasoner

    packed = _plans(checkpoint, monkeypatch, "1")
    dense = _plans(checkpoint, monkeypatch, "0")
    with monkeypatch.context() as patch:
        patch.setattr(modeling_reasoner, "fast_greedy_decode", greedy_decode)
        patch.setattr(fast_gpt2, "supports", lambda model: False)
        reference = _plans(checkpoint, monkeypatch, "0")
    assert packed == dense == reference
    assert sum(map(len, dense)) >= 20 and len({p for ps in dense for p in ps}) > 3  # real, varied plans


def test_the_same_rationales_step_by_step(checkpoint, monkeypatch) -> None:
    from deder_reasoner_node.modeling_reasoner import ReasoningPolicy

    from deder_training.data.synthetic_steps import synthetic_records

    torch.set_num_threads(1)
    reasoner = ReasoningPolicy.from_pretrained(checkpoint / "reasoner")
    rows = synthetic_records(n_episodes=4, seed=3)[:12]
    outputs = {}
    for enabled in ("0", "1"):
        monkeypatch.setenv("DEDER_ONEDNN", enabled)
        packed_linear.forget(reasoner)
        outputs[enabled] = [reasoner.generate(r["task"], r["subgraph"]) for r in rows]
    assert outputs["1"] == outputs["0"]
    assert all(any(r) for r in outputs["0"])
