"""Φ_P: plan grammar, beam search, constrained decoding, L_Plan, checkpoints."""

import json

import pytest
import torch
from deder_planner_node.beam_search import beam_search
from deder_planner_node.configuration_planner import PlannerConfig
from deder_planner_node.modeling_planner import PlanningPolicy
from deder_planner_node.plan_grammar import PLAN_GRAMMAR, admissible_plans, build_trie, plan_token_ids
from deder_pretrained.checkpoint import CheckpointError, write_manifest

ENTITIES = {"Apple", "CounterTop", "Fridge", "SinkBasin"}


def _grammatical(plan: str, entities: set[str]) -> bool:
    words = plan.split()
    if not words or words[0] not in PLAN_GRAMMAR:
        return False
    pattern = PLAN_GRAMMAR[words[0]]
    if len(words) - 1 != len(pattern):
        return False
    return all(w in entities or w == p for w, p in zip(words[1:], pattern, strict=True))


def test_admissible_plans_follow_table_a6() -> None:
    plans = admissible_plans(ENTITIES)
    assert "PickupObject Apple CounterTop" in plans and "End" in plans
    assert "CoolObject Apple Fridge" in plans and "PickupObject Apple Apple" not in plans
    assert all(_grammatical(p, ENTITIES | {"Microwave", "Fridge", "SinkBasin"}) for p in plans)


def test_trie_allows_exactly_the_admissible_continuations(plan_tokenizer) -> None:
    trie = build_trie(plan_tokenizer, ENTITIES)
    first = {plan_tokenizer.decode([t]).strip() for t in trie.allowed(())}
    assert first == set(PLAN_GRAMMAR)
    goto = tuple(plan_token_ids(plan_tokenizer, "GotoLocation"))
    assert {plan_tokenizer.decode([t]).strip() for t in trie.allowed(goto)} == ENTITIES
    assert trie.allowed(tuple(plan_token_ids(plan_tokenizer, "End"))) == [plan_tokenizer.eos_token_id]


def _fit(planner, rows, steps: int) -> float:
    """A few AdamW steps of L_Plan on ``rows``; returns the final loss."""
    opt = torch.optim.AdamW(planner.parameters(), lr=3e-3)
    sets, plans = [r["rationales"] for r in rows], [r["plan"] for r in rows]
    for _ in range(steps):
        loss = planner.plan_loss(sets, plans)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return planner.plan_loss(sets, plans).item()


def test_beam_search_matches_transformers_generate(make_planner, plan_records) -> None:
    """Our cached loop must pick what generate(num_beams=3, early_stopping=True) picks."""
    planner = make_planner(seed=3)
    _fit(planner, plan_records[:8], steps=12)  # partly trained: EOS competes, so early stopping matters
    for row in plan_records[:10]:
        prompt = planner.prompt_ids(row["rationales"])
        ours = beam_search(planner.backbone, prompt, planner.tokenizer.eos_token_id, 3, 8)
        ref = planner.backbone.generate(
            torch.tensor([prompt]), attention_mask=torch.ones(1, len(prompt), dtype=torch.long),
            num_beams=3, early_stopping=True, max_new_tokens=8, do_sample=False,
            eos_token_id=planner.tokenizer.eos_token_id, pad_token_id=planner.tokenizer.pad_token_id,
        )[0, len(prompt):].tolist()  # fmt: skip
        ref = [t for t in ref if t not in (planner.tokenizer.eos_token_id, planner.tokenizer.pad_token_id)]
        assert ours == ref


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_constrained_decoding_only_emits_grammatical_plans_over_kg_objects(make_planner, plan_records, seed) -> None:
    planner = make_planner(seed=seed)
    for row in plan_records[:3]:
        plan = planner.generate(row["rationales"], allowed_objects=ENTITIES)
        assert _grammatical(plan, ENTITIES | {"Microwave"}), plan


def test_training_lowers_plan_loss(make_planner, plan_records) -> None:
    planner = make_planner()
    rows = plan_records[:8]
    with torch.no_grad():
        before = planner.plan_loss([r["rationales"] for r in rows], [r["plan"] for r in rows]).item()
    assert _fit(planner, rows, steps=20) < 0.5 * before


def test_round_trip_and_broken_checkpoints(make_planner, plan_records, tmp_path) -> None:
    planner = make_planner(seed=5)
    path = planner.save_pretrained(tmp_path / "phi_p")
    loaded = PlanningPolicy.from_pretrained(path)
    for row in plan_records[:3]:
        assert loaded.generate(row["rationales"]) == planner.generate(row["rationales"])
        assert loaded.generate(row["rationales"], ENTITIES) == planner.generate(row["rationales"], ENTITIES)
    meta = json.loads((path / "policy_config.json").read_text())
    meta["planner"]["max_new_tokens"] = 10_000  # exceeds n_positions of the stored model
    (path / "policy_config.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="corrupt"):  # edited without a new manifest
        PlanningPolicy.from_pretrained(path)
    write_manifest(path, "planning_policy")
    with pytest.raises(CheckpointError, match="n_positions"):
        PlanningPolicy.from_pretrained(path)
    (path / "tokenizer.json").unlink()
    with pytest.raises(CheckpointError, match="tokenizer.json"):
        PlanningPolicy.from_pretrained(path)


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="num_beams"):
        PlannerConfig(num_beams=0)


def test_word_concatenation_tokenizes_plans_exactly(plan_tokenizer) -> None:
    """The fast trie path (plans as concatenated word ids) must equal tokenizing each plan in full."""
    from deder_planner_node.plan_grammar import _plan_ids

    plans = admissible_plans(ENTITIES | {"Microwave"})
    assert _plan_ids(plan_tokenizer, plans) == [plan_token_ids(plan_tokenizer, p) for p in plans]


def test_decoding_settings_of_one_call_leave_the_config_alone(make_planner, plan_records) -> None:
    """generate(num_beams=, max_new_tokens=, avoid_futile_repeat=) decodes as a policy configured so, and the
    policy's config is not touched (a node changes them at run time through these arguments)."""
    planner, narrow = make_planner(seed=3), make_planner(seed=3)
    _fit(planner, plan_records[:8], steps=12)
    narrow.load_state_dict(planner.state_dict())
    narrow.config.num_beams, narrow.config.max_new_tokens, narrow.config.avoid_futile_repeat = 1, 2, False
    before = planner.config.to_dict()
    for row in plan_records[:6]:
        ours = planner.generate(row["rationales"], num_beams=1, max_new_tokens=2, avoid_futile_repeat=False)
        assert ours == narrow.generate(row["rationales"])
    assert planner.config.to_dict() == before
    with pytest.raises(ValueError, match="num_beams"):
        planner.generate(plan_records[0]["rationales"], num_beams=0)
