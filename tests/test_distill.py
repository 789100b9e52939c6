"""Algorithm 1 end to end on tiny models: losses fall, runs resume exactly, DederPolicy wires U→V→Φ_R→Φ_P."""

import json
import math

import pytest
import torch
from deder_planner_node.plan_grammar import PLAN_GRAMMAR
from deder_pretrained.checkpoint import CheckpointError
from deder_reasoner_node.configuration_reasoner import ReasonerConfig

from deder_training.data.synthetic_steps import synthetic_records
from deder_training.evaluation.deder_policy import DederPolicy, deder_kg_factory, subgraph_entities
from deder_training.learning.distill import DistillConfig, train_planning_policy, train_reasoning_policy


@pytest.fixture(scope="module")
def rows():
    torch.set_num_threads(1)
    return synthetic_records(n_episodes=6, seed=2)


def _config(**overrides) -> DistillConfig:
    reasoner = ReasonerConfig(prompt_length=4, max_new_tokens=12, contrastive_weight=1.0)
    base = dict(reasoner_steps=24, planner_steps=24, batch_size=4, lr=3e-3, log_every=4, progress=False, reasoner=reasoner)
    return DistillConfig(**{**base, **overrides})


@pytest.fixture(scope="module")
def trained(rows, tmp_path_factory):
    out = tmp_path_factory.mktemp("distill")
    cfg = _config(output_dir=str(out), save_every=12)
    reasoner = train_reasoning_policy(rows, cfg)
    planner = train_planning_policy(rows, reasoner, cfg)
    return reasoner, planner, out


def _mean(metrics, key, part):
    values = [m[key] for m in metrics]
    k = max(1, len(values) // 3)
    return sum(values[:k]) / k if part == "first" else sum(values[-k:]) / k


def test_a_few_steps_lower_every_loss(trained) -> None:
    reasoner, planner, out = trained
    assert _mean(reasoner.metrics, "l_rtn", "last") < 0.5 * _mean(reasoner.metrics, "l_rtn", "first")
    assert _mean(reasoner.metrics, "l_con", "last") < _mean(reasoner.metrics, "l_con", "first")
    assert _mean(planner.metrics, "loss", "last") < 0.7 * _mean(planner.metrics, "loss", "first")
    saved = json.loads((out / "reasoner" / "metrics.json").read_text())
    assert saved == reasoner.metrics and saved[-1]["step"] == 24


def test_checkpoints_are_lerobot_style(trained) -> None:
    _, _, out = trained
    for name in ("reasoner", "planner"):
        ckpts = out / name / "checkpoints"
        assert sorted(p.name for p in ckpts.iterdir()) == ["000012", "000024", "last"]
        assert (ckpts / "last").resolve() == (ckpts / "000024").resolve()
        assert (ckpts / "last" / "pretrained_model" / "model.safetensors").is_file()
        assert (ckpts / "last" / "training_state" / "optimizer_state.safetensors").is_file()
    hashes = json.loads((out / "planner" / "checkpoints" / "last" / "pretrained_model" / "data_hashes.json").read_text())
    assert set(hashes) == {"records_sha256", "n_records", "rationales_sha256"}


def test_an_interrupted_run_resumes_to_the_same_weights(rows, tmp_path) -> None:
    steps = dict(reasoner_steps=6, save_every=3)
    straight = train_reasoning_policy(rows, _config(output_dir=str(tmp_path / "a"), **steps))
    train_reasoning_policy(rows, _config(output_dir=str(tmp_path / "b"), reasoner_steps=3, save_every=3))
    resumed = train_reasoning_policy(rows, _config(output_dir=str(tmp_path / "b"), **steps))
    for (name, a), (_, b) in zip(straight.state_dict().items(), resumed.state_dict().items(), strict=True):
        torch.testing.assert_close(a, b, msg=name)
    assert [m["step"] for m in resumed.metrics] == [m["step"] for m in straight.metrics]
    with pytest.raises(CheckpointError, match="other data"):
        train_reasoning_policy(rows[:-1], _config(output_dir=str(tmp_path / "b"), **steps))


def test_a_corrupt_last_checkpoint_falls_back_to_the_newest_intact_one(rows, tmp_path, caplog) -> None:
    """A damaged `last` (a truncated weights file) no longer fails every rerun: the run resumes from the
    newest intact step, says so, and reaches the uninterrupted weights; scratch files of a killed save
    are removed and never listed in a manifest."""
    import logging

    steps = dict(reasoner_steps=6, save_every=2)
    straight = train_reasoning_policy(rows, _config(output_dir=str(tmp_path / "a"), **steps))
    train_reasoning_policy(rows, _config(output_dir=str(tmp_path / "b"), reasoner_steps=4, save_every=2))
    ckpts = tmp_path / "b" / "reasoner" / "checkpoints"
    weights = ckpts / "000004" / "pretrained_model" / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:100])  # a save cut short
    (ckpts / "000004" / "pretrained_model" / ".tmp_killed_save").write_text("half")
    with caplog.at_level(logging.WARNING, logger="deder_training.learning.distill_checkpoints"):
        resumed = train_reasoning_policy(rows, _config(output_dir=str(tmp_path / "b"), **steps))
    assert "resuming from checkpoint 000002" in caplog.text and "000004" in caplog.text
    for (name, a), (_, b) in zip(straight.state_dict().items(), resumed.state_dict().items(), strict=True):
        torch.testing.assert_close(a, b, msg=name)
    rewritten = ckpts / "000004" / "pretrained_model"
    assert not (rewritten / ".tmp_killed_save").exists()
    assert not any(".tmp" in name for name in json.loads((rewritten / "manifest.json").read_text())["files"])
    for step in ("000002", "000004", "000006"):  # every save damaged: a clear error, not a traceback loop
        target = ckpts / step / "training_state" / "training_state.json"
        target.write_text("{broken")
    with pytest.raises(CheckpointError, match="no checkpoint can be resumed from"):
        train_reasoning_policy(rows, _config(output_dir=str(tmp_path / "b"), reasoner_steps=8, save_every=2))


def test_bad_records_are_rejected(rows) -> None:
    broken = [dict(rows[0], rationales=["only one"])]
    with pytest.raises(ValueError, match="m=7"):
        train_reasoning_policy(broken, _config())
    with pytest.raises(ValueError, match="subgraph"):
        train_reasoning_policy([{k: v for k, v in rows[0].items() if k != "subgraph"}], _config())


def test_deder_policy_with_a_simple_kg(trained, rows) -> None:
    reasoner, planner, _ = trained
    row = rows[1]
    calls = []

    def factory():
        def subgraph(task, last_plan, observation):
            calls.append(last_plan)
            return row["subgraph"]
        return subgraph

    policy = DederPolicy(reasoner, planner, factory, constrained=True)
    policy.reset(row["task"])
    plans = [policy.act("You arrive at loc 1."), policy.act("Nothing happens.")]
    assert calls == [None, plans[0]]  # U sees the previous plan a_{t-1}
    entities = subgraph_entities(row["subgraph"])
    for plan in plans:
        words = plan.split()
        assert words[0] in PLAN_GRAMMAR and all(w in entities | {"Microwave", "Fridge", "SinkBasin"} for w in words[1:])
    assert policy.last_step.rationales == reasoner.generate(row["task"], row["subgraph"])
    assert set(policy.last_step.latency) == {"kg", "reasoner", "planner"}


def test_deder_policy_over_the_embodied_kg(trained) -> None:
    from deder_kg_node.graph import KGConfig

    reasoner, planner, _ = trained
    policy = DederPolicy(reasoner, planner, deder_kg_factory(KGConfig(encoder="lexical")), constrained=True)
    task = "put a clean apple in fridge."
    policy.reset(task)
    first = "You are in the middle of a room. Looking quickly around you, you see a countertop 1, a fridge 1, and a sinkbasin 1.\n\nYour task is to: " + task
    plan = policy.act(first)
    assert plan.split()[0] in PLAN_GRAMMAR
    assert "CounterTop" in policy.last_step.subgraph or "Countertop" in policy.last_step.subgraph.title()
    policy.act("You arrive at loc 3. On the countertop 1, you see a apple 1.")
    assert "Apple" in policy.last_step.subgraph


def test_deder_policy_refuses_non_text_and_oversized_inputs(trained) -> None:
    """None / bytes are a TypeError saying what was expected; a task or observation past the nodes' text
    limit is a ValueError at once (a 1 MB task once cost 5.6 s and +300 MB per step); the batch path too."""
    from deder_kg_node.graph import KGConfig
    from deder_msgs_py.schemas import MAX_TEXT_CHARS

    from deder_training.evaluation.deder_policy import act_batch as deder_act_batch

    reasoner, planner, _ = trained
    policy = DederPolicy(reasoner, planner, deder_kg_factory(KGConfig(encoder="lexical")))
    for bad, kind, words in ((None, TypeError, "must be str, got NoneType"), (b"put a pen on desk", TypeError, "decode bytes"),
                             ("x" * (MAX_TEXT_CHARS + 1), ValueError, "over the limit")):
        with pytest.raises(kind, match=words):
            policy.reset(bad)
    policy.reset("put a pen on desk.")
    for bad, kind in ((None, TypeError), (b"You arrive.", TypeError), ("You see " * 1000, ValueError)):
        with pytest.raises(kind, match="observation"):
            policy.act(bad)
        with pytest.raises(kind, match="observation"):
            deder_act_batch([policy], [bad])
    assert policy.act("You are in the middle of a room. Looking quickly around you, you see a desk 1.").split()


def test_constrained_entities_are_the_whole_kg_not_only_the_retrieved_subgraph() -> None:
    """The issue's "objects present in the KG": a receptacle seen earlier but not retrieved this step (top_k
    1 keeps only the goal) may still be named by a constrained plan."""
    from deder_kg_node.graph import KGConfig
    from deder_msgs_py.prompts import format_subgraph

    from deder_training.evaluation.deder_policy import subgraph_stage

    kg_fn = deder_kg_factory(KGConfig(encoder="lexical", top_k=1))()
    task = "put a clean apple in fridge."
    first = "You are in the middle of a room. Looking quickly around you, you see a countertop 1, a fridge 1, and a drawer 2.\n\nYour task is to: " + task
    step = kg_fn(task, None, first)
    retrieved = subgraph_entities([t for t in step.subgraph if t[1] != "Task"])
    staged = subgraph_stage(lambda *_: step, task, None, first)
    entities = set(staged.entities)
    assert staged.subgraph == format_subgraph(step.subgraph) and entities == set(step.entities)
    assert retrieved < entities  # strictly more than the subgraph's own names
    assert {"CounterTop", "Fridge", "Drawer"} <= entities and "Drawer" not in retrieved
    later = subgraph_stage(kg_fn, task, "GotoLocation CounterTop", "You arrive at loc 3. On the countertop 1, you see a apple 1.")
    assert {"Apple", "Drawer"} <= later.entities  # the graph accumulates; nothing seen is forgotten


def test_no_progress_guard_skips_a_plan_that_changed_nothing(trained, rows) -> None:
    """EpisodeKG marks a_{t-1} futile after "Nothing happens." or a repeated observation; Φ_P then answers
    with its best other hypothesis (never a_{t-1}); with the guard off it is the plain beam argmax."""
    from deder_kg_node.episode import EpisodeKG
    from deder_kg_node.graph import KGConfig

    kg = EpisodeKG(KGConfig(encoder="lexical"))
    kg.reset("put a pen on desk.")
    arrive = "You arrive at loc 2. On the desk 1, you see a pen 1."
    kg.observe("You are in the middle of a room. Looking quickly around you, you see a desk 1.", None)
    assert kg.futile == set()
    kg.observe(arrive, "GotoLocation Desk")
    assert kg.futile == set()  # the arrival changed the observation
    kg.observe(arrive, "GotoLocation Desk")
    assert kg.futile == {"GotoLocation Desk"}  # same text again: the plan changed nothing
    kg.observe("Nothing happens.", "PutObject Pen Desk")
    assert kg.futile == {"PutObject Pen Desk", "GotoLocation Desk"}  # both changed nothing at the desk
    kg.observe("You pick up the pen 1 from the desk 1.", "PickupObject Pen Desk")
    assert kg.futile == {"PutObject Pen Desk"}  # progress: only the plan that would undo it is left out

    _, planner, _ = trained
    rationales = rows[0]["rationales"]
    plain = planner.generate(rationales)
    guarded = planner.generate(rationales, None, {plain})
    assert guarded and guarded != plain
    assert planner.generate(rationales, None, {"not the plan"}) == plain  # avoiding anything else: no change
    planner.config.avoid_futile_repeat = False
    try:  # guard off: the plain beam argmax (End included), whatever is avoided
        argmax = planner.generate(rationales)
        assert planner.generate(rationales, None, {argmax}) == argmax
    finally:
        planner.config.avoid_futile_repeat = True


def test_guard_falls_back_to_the_next_admissible_plan_when_every_beam_is_futile(trained, rows) -> None:
    """A traced run repeated `GotoLocation SinkBasin` -> `Nothing happens.` 20 times because all three
    beams were futile. The guard now rejects futile plans inside the constrained search, so the answer is
    the best admissible plan outside them, never a futile one, as long as the grammar has one left."""
    from deder_planner_node.beam_search import ranked_beam_search
    from deder_planner_node.plan_grammar import build_trie

    _, planner, _ = trained
    rationales, objects = rows[0]["rationales"], {"CounterTop", "Apple", "Fridge"}
    trie = build_trie(planner.tokenizer, objects)
    decode = lambda ids: planner.tokenizer.decode(ids, skip_special_tokens=True).strip()  # noqa: E731
    beams = planner.config.num_beams
    top = [decode(x) for x in ranked_beam_search(planner.backbone, planner.prompt_ids(rationales),
                                                 planner.tokenizer.eos_token_id, beams, 40, trie)[:beams]]
    assert len(top) == beams
    banned = set(top)
    for _ in range(3):  # ban the answer again and again: each time a new admissible plan comes back
        plan = planner.generate(rationales, objects, banned)
        assert plan not in banned and plan != "End"
        words = plan.split()
        assert words[0] in PLAN_GRAMMAR and set(words[1:]) <= objects
        banned.add(plan)
    planner.config.avoid_futile_repeat = False
    try:
        assert planner.generate(rationales, objects, banned) == top[0]  # the guard off: the plain argmax
    finally:
        planner.config.avoid_futile_repeat = True


def test_no_progress_guard_ends_only_when_the_next_action_rationale_says_end(trained, rows, monkeypatch) -> None:
    """With the guard on, a best hypothesis ``End`` gives way to the next one unless Φ_R's next-action
    rationale is End; off, or with nothing else left, the best stands. The search is fixed so the
    choice is the only thing under test."""
    import deder_planner_node.modeling_planner as modeling
    from deder_msgs_py.prompts import NEXT_ACTION_SLOT

    _, planner, _ = trained
    ids = {p: planner.tokenizer(p, add_special_tokens=False)["input_ids"] for p in ("End", "GotoLocation CounterTop")}
    assert all(planner.tokenizer.decode(v, skip_special_tokens=True).strip() == p for p, v in ids.items())

    def search(model, prompt, eos, beams, budget, trie=None, reject=None):  # ranks End first, as a stub
        return [x for x in (ids["End"], ids["GotoLocation CounterTop"]) if reject is None or not reject(x)]

    monkeypatch.setattr(modeling, "ranked_beam_search", search)

    def with_action(action: str) -> list[str]:
        rationales = list(rows[0]["rationales"])
        rationales[NEXT_ACTION_SLOT] = action
        return rationales

    assert planner.generate(with_action("GotoLocation")) == "GotoLocation CounterTop"
    assert planner.generate(with_action("")) == "GotoLocation CounterTop"
    assert planner.generate(with_action("End")) == "End"
    assert planner.generate(with_action("GotoLocation"), None, {"GotoLocation CounterTop"}) == "End"  # nothing else left
    planner.config.avoid_futile_repeat = False
    try:
        assert planner.generate(with_action("GotoLocation")) == "End"
    finally:
        planner.config.avoid_futile_repeat = True


def test_no_progress_guard_avoids_undoing_the_last_plan() -> None:
    """Putting an object back where it was just picked up (or picking up what was just put) returns the
    world to where it was: after a pickup that worked, the matching put is futile; after a failed
    pickup it is not (nothing to undo), and the next step forgets it."""
    from deder_kg_node.episode import EpisodeKG, undoing
    from deder_kg_node.graph import KGConfig

    assert undoing("PickupObject Pen GarbageCan") == "PutObject Pen GarbageCan"
    assert undoing("PutObject Pen Desk") == "PickupObject Pen Desk"
    assert undoing("GotoLocation Desk") is None and undoing("OpenObject Fridge") is None and undoing("End") is None
    kg = EpisodeKG(KGConfig(encoder="lexical"), search_memory=False)  # its own test
    kg.reset("put some pen on desk.")
    kg.observe("You are in the middle of a room. Looking quickly around you, you see a desk 1, a garbagecan 1.", None)
    kg.observe("You arrive at loc 6. On the garbagecan 1, you see a pen 2.", "GotoLocation GarbageCan")
    assert kg.futile == set()
    kg.observe("You pick up the pen 2 from the garbagecan 1.", "PickupObject Pen GarbageCan")
    assert kg.futile == {"PutObject Pen GarbageCan"}
    kg.observe("You arrive at loc 2. On the desk 1, you see a cd 1.", "GotoLocation Desk")
    assert kg.futile == set()  # somewhere else: putting the pen down is no undo here
    kg.observe("You put the pen 2 in/on the desk 1.", "PutObject Pen Desk")
    assert kg.futile == {"PickupObject Pen Desk"}
    kg.observe("Nothing happens.", "PickupObject Cd Desk")
    assert "PutObject Cd Desk" not in kg.futile and "PickupObject Cd Desk" in kg.futile  # it failed: nothing to undo


def test_a_heat_cool_or_clean_in_place_keeps_the_undo_of_the_pickup() -> None:
    """Taking an apple from the microwave, heating it there and putting it back is the same cycle as an
    undone pickup: the put stays futile through the heat, and leaves once the agent moves. Replayed
    through the KG, no plan the expert wrote is ever futile, and the kept undo is used."""
    from deder_kg_node.episode import EpisodeKG, kept_undo
    from deder_kg_node.graph import KGConfig

    from deder_training.data.expert_dataset import run_expert_episode, solvable_tasks

    assert kept_undo("PutObject Apple Microwave", "HeatObject Apple Microwave") == "PutObject Apple Microwave"
    assert kept_undo("PutObject Apple Microwave", "HeatObject Egg Microwave") is None  # another object
    assert kept_undo("PutObject Apple Microwave", "GotoLocation Fridge") is None
    assert kept_undo(None, "CoolObject Apple Fridge") is None
    tasks, _ = solvable_tasks(40, seed=11)
    kept = 0
    for task in [t for t in tasks if t.task_type.startswith(("pick_heat", "pick_cool", "pick_clean"))]:
        kg = EpisodeKG(KGConfig(encoder="lexical"))
        kg.reset(task.description)
        for row in run_expert_episode(task).rows:
            kg.observe(row["observation"], row["prev_plan"] or None)
            assert row["plan"] not in kg.futile, (task.task_id, row["step"], row["plan"], sorted(kg.futile))
            verb = (row["prev_plan"] or "").split()[:1]
            kept += verb in (["HeatObject"], ["CoolObject"], ["CleanObject"]) and any(
                p.startswith("PutObject") for p in kg.futile)
    assert kept >= 1  # some expert took the object from where it changed its state


def test_the_kg_affords_only_plans_that_can_succeed_now() -> None:
    """EpisodeKG.affordable_plans: what the agent can do where it is with what it holds (every expert
    plan of D_exp passes this test, docs/RESULTS.md session 15)."""
    from deder_kg_node.episode import EpisodeKG
    from deder_kg_node.graph import KGConfig

    kg = EpisodeKG(KGConfig(encoder="lexical"))
    kg.reset("put some pen on desk.")
    kg.observe("You are in the middle of a room. Looking quickly around you, you see a desk 1, a garbagecan 1.", None)
    start = set(kg.affordable_plans())
    assert {"GotoLocation Desk", "GotoLocation GarbageCan", "End"} <= start
    assert not any(p.split()[0] in ("PickupObject", "PutObject") for p in start)  # nothing seen, nothing held
    kg.observe("You arrive at loc 6. On the garbagecan 1, you see a pen 2.", "GotoLocation GarbageCan")
    there = set(kg.affordable_plans())
    assert "PickupObject Pen GarbageCan" in there and "GotoLocation GarbageCan" not in there
    assert "PickupObject Pen Desk" not in there and "PutObject Pen Desk" not in there
    kg.observe("You pick up the pen 2 from the garbagecan 1.", "PickupObject Pen GarbageCan")
    held = set(kg.affordable_plans())
    assert "PutObject Pen GarbageCan" in held and "PickupObject Pen GarbageCan" not in held
    kg.observe("You arrive at loc 2. On the desk 1, you see a cd 1.", "GotoLocation Desk")
    assert "PutObject Pen Desk" in set(kg.affordable_plans())
    # nothing goes into a receptacle while it is shut (the simulator refuses it): open it first
    kg.observe("You arrive at loc 3. The drawer 1 is closed.", "GotoLocation Drawer")
    shut = set(kg.affordable_plans())
    assert "OpenObject Drawer" in shut and "PutObject Pen Drawer" not in shut
    kg.observe("You open the drawer 1. The drawer 1 is open. In it, you see nothing.", "OpenObject Drawer")
    assert "PutObject Pen Drawer" in set(kg.affordable_plans())


def test_once_an_object_is_cut_only_a_sliced_one_is_picked_up() -> None:
    """After the KG shows a potato sliced, ``PickupObject Potato R`` is afforded only where a sliced potato
    lies at the agent's receptacle: the whole one on the table looks the same in a type-level plan."""
    from deder_kg_node.episode import EpisodeKG
    from deder_kg_node.graph import KGConfig

    kg = EpisodeKG(KGConfig(encoder="lexical"))
    kg.reset("clean some sliced potato and put it in fridge.")
    kg.observe("You arrive at loc 1. On the diningtable 1, you see a potato 1.", "GotoLocation DiningTable")
    assert "PickupObject Potato DiningTable" in kg.affordable_plans()  # nothing cut yet: any potato
    kg.observe("You arrive at loc 2. On the garbagecan 1, you see a potato 2.", "GotoLocation GarbageCan")
    kg.observe("You sliced the potato 2 with the knife 1.", "SliceObject Potato")
    kg.observe("You put the knife 1 in/on the garbagecan 1.", "PutObject Knife GarbageCan")
    assert "PickupObject Potato GarbageCan" in kg.affordable_plans()
    kg.observe("You arrive at loc 1. On the diningtable 1, you see a potato 1.", "GotoLocation DiningTable")
    assert "PickupObject Potato DiningTable" not in kg.affordable_plans()


def test_constrained_decoding_writes_only_the_plans_the_kg_affords(trained, rows) -> None:
    """With ``afford`` the constrained search holds exactly those plans: Φ_P answers with one of them (not
    its unrestricted best, left out here), the guard still bans among them, and an empty list restricts
    nothing."""
    _, planner, _ = trained
    rationales, objects = rows[0]["rationales"], {"CounterTop", "Apple", "Fridge", "Mug"}
    best = planner.generate(rationales, objects)
    afford = [p for p in ("GotoLocation Fridge", "PickupObject Mug CounterTop", "OpenObject Fridge") if p != best]
    first = planner.generate(rationales, objects, afford=[*afford, "End"])
    assert first in afford  # End is banned too: Φ_R's next action is not End
    second = planner.generate(rationales, objects, {first}, afford=[*afford, "End"])
    assert second in afford and second != first
    assert planner.generate(rationales, objects, afford=[]) == best


def test_no_progress_guard_closes_cycles_back_to_an_earlier_situation() -> None:
    """A plan issued earlier in the same situation (same observation, same held objects) is futile when
    the episode comes back there: GotoLocation ArmChair grounded to armchair 1, 2, 1, ... is a cycle.
    A plan that changed nothing keeps the situation it was issued in, so failures at one place add up
    there and not at the next place that fails."""
    from deder_kg_node.episode import EpisodeKG
    from deder_kg_node.graph import KGConfig

    kg = EpisodeKG(KGConfig(encoder="lexical"), search_memory=False)  # its own test
    kg.reset("put a laptop in armchair.")
    one = "You arrive at loc 10. On the armchair 1, you see a pillow 1."
    two = "You arrive at loc 5. On the armchair 2, you see a keychain 3."
    kg.observe("You are in the middle of a room. Looking quickly around you, you see a armchair 1, a armchair 2.", None)
    kg.observe(one, "GotoLocation ArmChair")
    assert kg.futile == set()
    kg.observe(two, "GotoLocation ArmChair")
    assert kg.futile == set()  # armchair 2 is new
    kg.observe(one, "GotoLocation ArmChair")
    assert kg.futile == {"GotoLocation ArmChair"}  # back at armchair 1, where this plan led on to here
    kg.observe("Nothing happens.", "OpenObject ArmChair")
    assert kg.futile == {"GotoLocation ArmChair", "OpenObject ArmChair"}  # both tried at armchair 1
    kg.observe("Nothing happens.", "CloseObject ArmChair")
    assert kg.futile == {"GotoLocation ArmChair", "OpenObject ArmChair", "CloseObject ArmChair"}
    kg.observe("You pick up the pillow 1 from the armchair 1.", "PickupObject Pillow ArmChair")
    assert kg.futile == {"PutObject Pillow ArmChair"}  # a new situation; only the undo is left out
    kg.observe(two, "GotoLocation ArmChair")
    assert kg.futile == set()  # armchair 2 again, but now holding the pillow: a new situation
    kg.observe("Nothing happens.", "PutObject Pillow Sofa")
    assert kg.futile == {"PutObject Pillow Sofa"}  # the failures at armchair 1 were another situation
    kg.reset("put a laptop in armchair.")
    kg.observe(one, None)
    assert kg.futile == set()  # a new episode forgets the last one's situations


def test_pretrained_weights_load_from_a_local_directory(rows, tmp_path) -> None:
    """A local save_pretrained dir (as a user's t5-small would be) is used with its own tokenizer."""
    from deder_training.learning.model_sizes import build_reasoning_policy, build_t5
    from deder_training.learning.tokenization import tokenizer_from_records

    tokenizer = tokenizer_from_records(rows)
    source, _ = build_t5("tiny", tokenizer)
    source.save_pretrained(tmp_path / "t5")
    tokenizer.save_pretrained(tmp_path / "t5")
    policy = build_reasoning_policy("tiny", tokenizer, ReasonerConfig(prompt_length=4), pretrained=tmp_path / "t5")
    for (name, a), (_, b) in zip(source.state_dict().items(), policy.backbone.state_dict().items(), strict=True):
        assert torch.equal(a, b), name
    assert len(policy.tokenizer) == len(tokenizer)
    # Nothing there: built from config instead, never a download (HF_HUB_OFFLINE is set for tests).
    fallback = build_reasoning_policy("tiny", tokenizer, ReasonerConfig(prompt_length=4), pretrained=tmp_path / "none")
    assert fallback.backbone.config.d_model == 192


@pytest.mark.parametrize("mode", ["single_step", "iterative"])
def test_length_chunked_losses_equal_one_padded_batch(rows, mode) -> None:
    """Encoding the step's rows in length-sorted chunks changes the arithmetic, not the losses."""
    import random

    from deder_training.learning.distill import reasoner_terms
    from deder_training.learning.model_sizes import build_reasoning_policy
    from deder_training.learning.tokenization import tokenizer_from_records

    policy = build_reasoning_policy("tiny", tokenizer_from_records(rows), ReasonerConfig(prompt_length=4, mode=mode))
    policy.eval()
    batch = list(range(0, len(rows), max(1, len(rows) // 8)))[:8]
    with torch.no_grad():
        whole = reasoner_terms(policy, rows, batch, random.Random(3), chunk_rows=None)
        chunked = reasoner_terms(policy, rows, batch, random.Random(3), chunk_rows=3)
    assert float(whole["l_con"]) > 0.0
    for key in ("l_rtn", "l_con"):
        assert torch.allclose(whole[key], chunked[key], rtol=1e-4, atol=1e-4), (key, whole[key], chunked[key])



def test_packed_psi_gives_the_losses_and_gradients_of_per_slot_psi(rows, monkeypatch) -> None:
    """Ψ on the packed layout (text rows projected once, text-to-text attention once per step) is a
    throughput change only: the same L_Rtn, L_Con and parameter gradients on a fixed batch as Ψ run
    slot by slot on the same encodings."""
    import random

    from deder_reasoner_node.prompt_attention import PromptedAttention

    from deder_training.learning.distill import reasoner_terms
    from deder_training.learning.model_sizes import build_reasoning_policy
    from deder_training.learning.tokenization import tokenizer_from_records

    policy = build_reasoning_policy("tiny", tokenizer_from_records(rows), ReasonerConfig(prompt_length=4))
    policy.eval().double()  # no dropout, and float64 so the two orders of summation agree closely
    batch = list(range(0, len(rows), max(1, len(rows) // 8)))[:8]

    def terms_and_grads() -> tuple[dict, dict]:
        policy.zero_grad()
        terms = reasoner_terms(policy, rows, batch, random.Random(3))
        terms["loss"].backward()
        return terms, {n: p.grad.clone() for n, p in policy.named_parameters() if p.grad is not None}

    calls = []
    original = PromptedAttention.__dict__["_prompt_positions"].__func__
    monkeypatch.setattr(PromptedAttention, "_prompt_positions",
                        staticmethod(lambda mask, shared: calls.append(1) or original(mask, shared)))
    packed, packed_grads = terms_and_grads()
    assert calls  # the packed path ran
    monkeypatch.setattr(PromptedAttention, "_prompt_positions", staticmethod(lambda mask, shared: None))
    per_slot, per_slot_grads = terms_and_grads()
    for key in ("l_rtn", "l_con"):
        assert torch.allclose(packed[key], per_slot[key], rtol=1e-4, atol=1e-4), (key, packed[key], per_slot[key])
    assert packed_grads.keys() == per_slot_grads.keys() and any(n.startswith("psi.") for n in packed_grads)
    for name, grad in packed_grads.items():
        ref = per_slot_grads[name]
        assert float((grad - ref).norm()) <= 1e-9 * float(ref.norm()) + 1e-12, (name, float((grad - ref).norm()))

def test_lr_schedule_warms_up_then_decays() -> None:
    cosine = DistillConfig(lr=1e-3, lr_schedule="cosine", warmup_fraction=0.1)
    lrs = [cosine.lr_at(s, 100) for s in range(100)]
    assert lrs[0] < lrs[5] < lrs[9] == pytest.approx(1e-3 * 0.5 * (1 + math.cos(math.pi * 0.09)))
    assert all(a >= b for a, b in zip(lrs[10:], lrs[11:], strict=False)) and lrs[-1] < 1e-5
    constant = DistillConfig(lr=1e-3, warmup_fraction=0.1)
    assert [constant.lr_at(s, 100) for s in (0, 9, 50, 99)] == [1e-4, 1e-3, 1e-3, 1e-3]
    with pytest.raises(ValueError, match="lr_schedule"):
        DistillConfig(lr_schedule="linear")


def test_a_grounded_policy_has_the_types_its_human_tasks_name_in_its_vocabulary() -> None:
    """With ReasonerConfig.ground_task, the domain tokenizer is built over the grounded inputs: a type that a
    human task names but no subgraph holds yet (KeyChain for 'the keys') is a word, not <unk>."""
    from deder_training.learning.tokenization import tokenizer_from_records

    rows = [{**r, "task": "put the keys on the couch"} for r in synthetic_records(n_episodes=2, seed=0)]
    assert all("KeyChain" not in r["subgraph"] for r in rows)
    plain, grounded = tokenizer_from_records(rows), tokenizer_from_records(rows, ground=True)
    assert "▁KeyChain" not in plain.get_vocab() and "▁KeyChain" in grounded.get_vocab()
    config = DistillConfig(reasoner_steps=1, copy_pretrain_steps=0, batch_size=2, progress=False,
                           reasoner=ReasonerConfig(prompt_length=2, max_new_tokens=4, ground_task=True))
    policy = train_reasoning_policy(rows, config)
    assert policy.config.ground_task and "▁KeyChain" in policy.tokenizer.get_vocab()
