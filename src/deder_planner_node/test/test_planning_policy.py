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


def _bpe_tokenizer():
    """A small byte-level BPE (GPT-2's scheme) whose merges split names into several tokens, so that one
    name's ids are a prefix of another's (``Apple`` / ``AppleSliced``)."""
    from tokenizers import Tokenizer, models, pre_tokenizers, trainers
    from transformers import PreTrainedTokenizerFast

    words = sorted(set(PLAN_GRAMMAR) | {"Apple", "AppleSliced", "CounterTop", "Fridge", "Microwave", "SinkBasin"})
    bpe = Tokenizer(models.BPE(unk_token="<unk>"))
    bpe.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    trainer = trainers.BpeTrainer(vocab_size=300, special_tokens=["<pad>", "<unk>", "<eos>"],
                                  initial_alphabet=pre_tokenizers.ByteLevel.alphabet())
    bpe.train_from_iterator([" ".join(words)] * 4 + ["=> Apple", "Apple"] * 4, trainer)
    return PreTrainedTokenizerFast(tokenizer_object=bpe, pad_token="<pad>", unk_token="<unk>", eos_token="<eos>")


@pytest.mark.parametrize("kind", ["word", "bpe"])
@pytest.mark.parametrize("entities", [
    {"Apple", "AppleSliced", "CounterTop", "Fridge", "Microwave", "SinkBasin", "NotInVocab"},
    {"Microwave"},  # no object for HeatObject, no second name for PickupObject: those verbs never start
    {"Apple"},
])  # fmt: skip
def test_the_lazy_grammar_trie_allows_what_the_enumerated_trie_allows(plan_tokenizer, kind, entities) -> None:
    """GrammarTrie (build_trie's, walked lazily) against PlanTrie over admissible_plans: the same ids
    after every prefix of the grammar and after every one-token step out of it."""
    from deder_planner_node.plan_grammar import GrammarTrie, PlanTrie, _plan_ids

    tokenizer = plan_tokenizer if kind == "word" else _bpe_tokenizer()
    unk = tokenizer.unk_token_id
    plans = [ids for ids in _plan_ids(tokenizer, admissible_plans(entities)) if unk not in ids]
    explicit = PlanTrie(plans, tokenizer.eos_token_id)
    lazy = build_trie(tokenizer, entities)
    assert isinstance(lazy, GrammarTrie)
    if kind == "bpe" and "AppleSliced" in entities:  # the case the walk must branch on: a name ending where a longer one goes on
        apple, sliced = (tuple(plan_token_ids(tokenizer, w)) for w in ("Apple", "AppleSliced"))
        assert sliced[: len(apple)] == apple and len(sliced) > len(apple)
    prefixes = set(explicit._next)
    assert len(prefixes) > (100 if len(entities) > 2 else 3)
    vocab = range(len(tokenizer))
    for prefix in sorted(prefixes):
        assert lazy.allowed(prefix) == explicit.allowed(prefix), prefix
        for token in vocab:  # one step further: inside the grammar exactly where the explicit trie is
            longer = (*prefix, token)
            if longer not in prefixes and token != tokenizer.eos_token_id:
                assert lazy.allowed(longer) == [], longer


def test_the_compact_gpt2_loop_gives_hf_logits_and_the_same_search(make_planner, plan_records, monkeypatch) -> None:
    """fast_gpt2.BeamDecoder against GPT2LMHeadModel with its cache: the same logits (1e-5) after the
    prompt and after beams were repeated and reordered; and ranked_beam_search ranks the same plans
    through either loop, constrained and free."""
    from deder_planner_node.beam_search import ranked_beam_search
    from transformers import DynamicCache

    from deder_planner_node import fast_gpt2

    planner = make_planner(seed=5)
    _fit(planner, plan_records[:8], steps=10)
    planner.eval()
    model, prompt = planner.backbone, planner.prompt_ids(plan_records[0]["rationales"])
    decoder = fast_gpt2.BeamDecoder(model, prompt, 4)
    with torch.no_grad():
        cache = DynamicCache()
        ref = model(input_ids=torch.tensor([prompt]), cache=cache, use_cache=True).logits[:, -1]
        torch.testing.assert_close(decoder.first, ref, atol=1e-5, rtol=1e-5)
        cache.batch_repeat_interleave(3)
        tokens = [5, 7, 9]
        ref = model(input_ids=torch.tensor(tokens)[:, None], cache=cache, use_cache=True).logits[:, -1]
        torch.testing.assert_close(decoder.step([0, 0, 0], tokens), ref, atol=1e-5, rtol=1e-5)
        cache.reorder_cache(torch.tensor([2, 0]))
        ref = model(input_ids=torch.tensor([[11], [13]]), cache=cache, use_cache=True).logits[:, -1]
        torch.testing.assert_close(decoder.step([2, 0], [11, 13]), ref, atol=1e-5, rtol=1e-5)
    trie = build_trie(planner.tokenizer, ENTITIES)
    eos = planner.tokenizer.eos_token_id
    for row in plan_records[:6]:
        prompt = planner.prompt_ids(row["rationales"])
        fast = [ranked_beam_search(model, prompt, eos, 3, 8, t) for t in (trie, None)]
        with monkeypatch.context() as patch:
            patch.setattr(fast_gpt2, "supports", lambda model: False)
            assert [ranked_beam_search(model, prompt, eos, 3, 8, t) for t in (trie, None)] == fast
    planner.train()
    with pytest.raises(ValueError, match="HF's modules"):
        fast_gpt2.BeamDecoder(model, prompt, 4)  # dropout in training mode: only HF's stack has it


def test_the_compact_teacher_forced_pass_gives_hf_log_likelihoods_and_gradients(make_planner, plan_records) -> None:
    """L_Plan through fast_gpt2.teacher_forced_logits (right-padded rows of different lengths) against
    GPT2LMHeadModel with its attention mask: the same log-likelihoods and the same gradient on every
    parameter, from a fitted planner."""
    planner = make_planner(seed=3)
    _fit(planner, plan_records[:8], steps=10)
    planner.train()
    rows = plan_records[:6]

    def run(impl: str):
        planner.loss_impl = impl
        planner.zero_grad(set_to_none=True)
        ll = planner.plan_log_likelihood([r["rationales"] for r in rows], [r["plan"] for r in rows])
        (-ll.sum()).backward()
        return ll.detach(), {k: p.grad.clone() for k, p in planner.named_parameters() if p.grad is not None}

    ref_ll, ref_grad = run("hf")
    fast_ll, fast_grad = run("fast")
    assert len({len(planner.prompt_ids(r["rationales"])) for r in rows}) > 1  # really padded
    torch.testing.assert_close(fast_ll, ref_ll, atol=1e-4, rtol=1e-5)
    assert fast_grad.keys() == ref_grad.keys() and len(ref_grad) > 10
    for name, grad in ref_grad.items():
        torch.testing.assert_close(fast_grad[name], grad, atol=1e-4, rtol=1e-3, msg=name)
