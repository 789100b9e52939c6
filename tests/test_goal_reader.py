"""The learned goal reader (issue 41): a tiny reader trained on real ALFRED train annotations reads them
back; readings, probabilities and the goal text; save/load round trip; a missing or corrupt reader folder
and a missing or empty split are one clear error; the hand-rules baseline; ``deder goals train|eval``."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from deder_kg_node.embeddings import LexicalEncoder, make_encoder
from deder_kg_node.goal_reader import KINDS, SLOTS, EpisodeReading, GoalReader, Reading, Settled, goal_text, settle
from deder_task.goal_templates import goal_match

from deder_training.cli import main
from deder_training.goals.goal_rows import GoalRow, data_hash, read_split, split_fold, trial_slots
from deder_training.goals.goal_scoring import score
from deder_training.goals.goal_training import FinetuneConfig, HeadConfig, embed, finetune, train_heads
from deder_training.goals.rules_reader import rules_slots, template_slots

ROOT = Path(__file__).resolve().parents[1]
TRAIN = ROOT.parent / "shared" / "data" / "alfred" / "json_2.1.0" / "train"
needs_data = pytest.mark.skipif(not TRAIN.is_dir(), reason=f"{TRAIN} is not here (../shared/data)")
HEAT = {"kind": "pick_heat_then_place_in_recep", "object": "Egg", "receptacle": "CounterTop", "mrecep": "",
        "lamp": "", "sliced": False}
LOOK = {"kind": "look_at_obj_in_light", "object": "AlarmClock", "receptacle": "", "mrecep": "", "lamp": "DeskLamp",
        "sliced": False}
MOVE = {"kind": "pick_and_place_with_movable_recep", "object": "Apple", "receptacle": "Fridge", "mrecep": "Plate",
        "lamp": "", "sliced": True}


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    import torch

    torch.set_num_threads(1)


def _synthetic() -> list[GoalRow]:
    texts = [("warm up an egg and set it on the counter", HEAT), ("heat the egg then leave it on the counter", HEAT),
             ("look at the alarm clock under the desk lamp", LOOK), ("examine a clock by the lamp light", LOOK),
             ("put a slice of apple on a plate in the fridge", MOVE), ("slice an apple, plate it, fridge it", MOVE)]
    return [GoalRow(f"t{i}/trial/{i}", f"trial{i}", text, slots) for i, (text, slots) in enumerate(texts)]


@pytest.fixture(scope="module")
def lexical_reader() -> tuple[GoalReader, list[GoalRow]]:
    rows = _synthetic()
    encoder = LexicalEncoder()
    reader, losses = train_heads(embed(encoder, [r.text for r in rows], progress=False), rows,
                                 HeadConfig(epochs=150, weight_decay=0.0), "lexical", encoder, progress=False)
    assert losses[-1] < losses[0]
    return reader, rows


def test_goal_text_is_the_alfworld_template_and_reads_back() -> None:
    assert goal_text(HEAT) == "put a hot egg in countertop"
    assert goal_text(LOOK) == "look at alarmclock under the desklamp"
    assert goal_text(MOVE) == "put sliced apple in a plate and then put them in fridge"
    for slots in (HEAT, LOOK, MOVE):
        assert goal_match(goal_text(slots)) is not None and template_slots(goal_text(slots)) == slots


def test_a_reading_has_consistent_slots_and_probabilities_in_0_1(lexical_reader) -> None:
    reader, rows = lexical_reader
    readings = reader.read_many([r.text for r in rows])
    assert [r.slots() for r in readings] == [r.slots for r in rows]  # six texts, read back
    look = reader.read("look at the alarm clock under the desk lamp")
    assert look.goal == "look at alarmclock under the desklamp" and look.receptacle == "" and look.mrecep == ""
    for reading in readings:
        assert set(reading.probs) == set(SLOTS) and all(0.0 <= p <= 1.0 for p in reading.probs.values())
        assert reading.doubt[1] == min(reading.probs.values())
    probs = reader.probabilities(reader.encoder.encode([r.text for r in rows]))
    for slot, p in probs.items():
        assert p.shape == (len(rows), len(reader.labels[slot])) and ((p >= 0) & (p <= 1)).all()
        np.testing.assert_allclose(p.sum(axis=1), 1.0, rtol=1e-5)
    with pytest.raises(TypeError, match="sequence of strings"):
        reader.read_many("one text")


def test_save_and_load_give_the_same_readings(lexical_reader, tmp_path: Path) -> None:
    reader, rows = lexical_reader
    folder = reader.save(tmp_path / "reader")
    assert sorted(p.name for p in folder.iterdir()) == ["config.json", "weights.npz"]
    loaded = GoalReader.load(folder)
    assert loaded.encoder_name == "lexical" and loaded.labels == reader.labels and loaded.meta == reader.meta
    texts = [r.text for r in rows] + ["put the egg somewhere warm"]
    assert loaded.read_many(texts) == reader.read_many(texts)


def test_a_missing_or_corrupt_reader_folder_is_a_clear_error(lexical_reader, tmp_path: Path) -> None:
    reader, _ = lexical_reader
    with pytest.raises(ValueError, match=f"goal reader {tmp_path / 'nowhere'}: no such folder"):
        GoalReader.load(tmp_path / "nowhere")
    folder = reader.save(tmp_path / "reader")
    (folder / "weights.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match=f"goal reader {folder}: not a readable goal reader folder"):
        GoalReader.load(folder)
    folder = reader.save(tmp_path / "reader2")
    (folder / "config.json").write_text("{ broken")
    with pytest.raises(ValueError, match=str(folder)):
        GoalReader.load(folder)
    folder = reader.save(tmp_path / "reader3")
    config = json.loads((folder / "config.json").read_text())
    config["labels"]["object"] = config["labels"]["object"][:-1]  # a label fewer than the weights have
    (folder / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match="head object has weights"):
        GoalReader.load(folder)
    folder = reader.save(tmp_path / "reader4")
    (folder / "config.json").unlink()
    with pytest.raises(ValueError, match="config.json"):
        GoalReader.load(folder)


def test_rules_baseline_reads_templates_and_words() -> None:
    assert rules_slots("put a hot egg in countertop") == HEAT
    assert rules_slots("Put a cold egg in the microwave.") == {**HEAT, "kind": "pick_cool_then_place_in_recep",
                                                               "receptacle": "Microwave"}
    assert rules_slots("Look at the alarm clock under the lamp.")["kind"] == "look_at_obj_in_light"
    assert rules_slots("walk around the room") is None


def test_score_counts_exact_match_slots_and_confusions() -> None:
    rows = _synthetic()[:3]
    metrics = score(rows, [HEAT, {**HEAT, "receptacle": "Fridge"}, None])
    assert metrics["exact_match"] == pytest.approx(100 / 3, abs=0.01) and metrics["slot_accuracy"]["receptacle"] == 33.33
    assert metrics["no_reading"] == pytest.approx(33.33)
    first = metrics["confusions"][0]
    assert {first["slot"], first["count"]} <= {"receptacle", "goal", 1}


def test_trial_slots_keep_only_the_slots_a_kind_has() -> None:
    traj = {"task_type": "look_at_obj_in_light", "pddl_params": {"object_target": "AlarmClock", "parent_target": "Desk",
                                                                 "toggle_target": "DeskLamp", "object_sliced": False}}
    assert trial_slots(traj) == LOOK
    assert trial_slots({"task_type": "fly", "pddl_params": {"object_target": "Apple"}}) is None


@pytest.mark.parametrize("make", ["missing", "empty"])
def test_eval_on_a_missing_or_empty_split_is_one_error_line(make, tmp_path: Path, capsys) -> None:
    split = tmp_path / "split"
    if make == "empty":
        split.mkdir()
    assert main(["goals", "eval", "--split", str(split), "--goal-reader", "rules", "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("deder goals: error: split ") and str(split) in err[0]


def test_the_cli_exits_non_zero_without_a_traceback(tmp_path: Path) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    env.pop("DEDER_DEBUG", None)
    done = subprocess.run([sys.executable, "-m", "deder_training.cli", "goals", "eval", "--split", str(tmp_path / "x"),
                           "--goal-reader", "rules"], capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines() == [f"deder goals: error: split {tmp_path / 'x'}: no such folder"]


@needs_data
def test_a_tiny_reader_reads_back_real_alfred_annotations(tmp_path: Path) -> None:
    rows = read_split(TRAIN, limit=32)
    assert len(rows) == 32 and len({r.slots["kind"] for r in rows}) >= 5
    assert read_split(TRAIN, limit=32) == rows and data_hash(read_split(TRAIN, limit=32)) == data_hash(rows)
    train, held = split_fold(read_split(TRAIN, limit=300))
    assert not {r.trial for r in train} & {r.trial for r in held} and 10 <= len(held) <= 60
    encoder = make_encoder("minilm")
    reader, _ = train_heads(embed(encoder, [r.text for r in rows], progress=False), rows,
                            HeadConfig(epochs=300, weight_decay=0.0), "minilm", encoder, progress=False)
    readings = reader.read_many([r.text for r in rows])
    assert score(rows, [r.slots() for r in readings])["exact_match"] >= 90.0
    assert all(0.0 <= p <= 1.0 for r in readings for p in r.probs.values())
    assert all(r.kind in KINDS and goal_match(r.goal) is not None for r in readings)
    again = GoalReader.load(reader.save(tmp_path / "reader"), encoder=encoder)
    assert again.read_many([r.text for r in rows]) == readings


@needs_data
def test_goals_train_and_eval_commands(tmp_path: Path, capsys) -> None:
    split = tmp_path / "train"
    for trial in sorted(TRAIN.glob("*/*/traj_data.json"))[::900][:8]:  # 8 trials over the task types
        dest = split / trial.parent.relative_to(TRAIN)
        dest.mkdir(parents=True)
        shutil.copy(trial, dest / "traj_data.json")
    out = tmp_path / "out"
    assert main(["goals", "train", "--split", str(split), "--out", str(out), "--holdout", "0", "--model", "heads",
                 "--epochs", "200"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["n_held_out"] == 0 and metrics["scores"]["train"]["exact_match"] >= 80.0
    assert len(metrics["data_hash"]) == 64 and metrics["config"]["settings"]["epochs"] == 200
    for reader in (str(out / "reader"), "rules"):
        assert main(["goals", "eval", "--split", str(split), "--goal-reader", reader, "--out", str(out / reader[-5:])]) == 0
        results = json.loads((out / reader[-5:] / "results.json").read_text())
        assert results["data_hash"] == metrics["data_hash"] and results["metrics"]["n"] == metrics["n_train"]
        assert len((out / reader[-5:] / "predictions.jsonl").read_text().splitlines()) == metrics["n_train"]
    printed = capsys.readouterr().out
    assert "exact match" in printed and "per slot %" in printed
    assert main(["goals", "train", "--split", str(tmp_path / "valid_seen"), "--out", str(out)]) == 1


DOUBTFUL = Reading("pick_heat_then_place_in_recep", "Egg", "DiningTable", "", "", False,
                   probs={"kind": 0.99, "object": 0.98, "receptacle": 0.6, "mrecep": 1.0, "lamp": 1.0, "sliced": 0.99},
                   alternatives={"object": (("Egg", 0.98),), "receptacle": (("DiningTable", 0.6), ("SideTable", 0.3))})


def test_a_doubtful_slot_is_settled_on_the_room_and_only_then() -> None:
    settled, done = settle(DOUBTFUL, {"SideTable", "Egg", "Fridge"}, 0.9)
    assert settled.receptacle == "SideTable" and settled.goal == "put a hot egg in sidetable"
    assert done == [Settled("receptacle", "DiningTable", 0.6, "SideTable")] and settled.probs["receptacle"] == 0.3
    assert settle(DOUBTFUL, {"SideTable"}, 0.5) == (DOUBTFUL, [])  # sure enough at this threshold
    assert settle(DOUBTFUL, {"DiningTable", "SideTable"}, 0.9) == (DOUBTFUL, [])  # the room has the value read
    assert settle(DOUBTFUL, {"Desk"}, 0.9) == (DOUBTFUL, [])  # no likely value in the room
    assert settle(DOUBTFUL, {"SideTable"}, 0.0) == (DOUBTFUL, [])  # threshold 0: never
    unsure_object = replace(DOUBTFUL, probs={**DOUBTFUL.probs, "object": 0.5},
                            alternatives={**DOUBTFUL.alternatives, "object": (("Egg", 0.5), ("Apple", 0.4))})
    # an object not seen yet may still be found: only the receptacle, which the first observation lists, settles
    assert settle(unsure_object, {"Apple", "DiningTable"}, 0.9) == (unsure_object, [])


def test_an_episode_reading_settles_once_and_says_what_it_decided() -> None:
    episode = EpisodeReading(DOUBTFUL, 0.9, "learned")
    assert episode.goal == "put a hot egg in diningtable" and episode.observe({"Fridge"}) is None
    assert episode.observe({"Fridge", "SideTable"}) == "put a hot egg in sidetable"
    assert episode.observe({"Fridge", "SideTable", "DiningTable"}) is None  # the slot holds a seen value now
    summary = episode.summary()
    assert summary["goal"] == "put a hot egg in sidetable" and summary["slots"]["receptacle"] == "SideTable"
    assert summary["settled"] == [{"slot": "receptacle", "read": "DiningTable", "prob": 0.6, "value": "SideTable"}]
    json.dumps(summary)  # published on /diagnostics as JSON


def test_the_kg_settles_the_goal_on_the_receptacles_the_room_lists() -> None:
    from deder_kg_node.episode import EpisodeKG
    from deder_kg_node.graph import KGConfig

    kg = EpisodeKG(KGConfig(encoder="lexical"))
    kg.reset(DOUBTFUL.goal)
    kg.goal_reading = EpisodeReading(DOUBTFUL, 0.9)
    kg.observe("You are in the middle of a room. Looking quickly around you, you see a fridge 1, and a sidetable 1.",
               None)
    assert kg.task == "put a hot egg in sidetable"
    off = EpisodeKG(KGConfig(encoder="lexical"), seen_goal=False)  # the rule seen_goal off: never settled
    off.reset(DOUBTFUL.goal)
    off.goal_reading = EpisodeReading(DOUBTFUL, 0.9)
    off.observe("You are in the middle of a room. Looking quickly around you, you see a sidetable 1.", None)
    assert off.task == DOUBTFUL.goal


class _Reasoner:
    def generate_batch(self, tasks, subgraphs):
        self.tasks = list(tasks)
        return [["put a hot egg in countertop", "Agent At Room", "none", "find egg", "none", "none",
                 "GotoLocation CounterTop"] for _ in tasks]


class _Planner:
    class config:  # noqa: N801 - the attribute the policy reads
        inputs = "rationales"

    def generate(self, rationales, entities, avoid, afford=None):
        return "GotoLocation CounterTop"


def test_the_policy_reads_the_instruction_at_reset_with_the_learned_reader(lexical_reader) -> None:
    from deder_kg_node.graph import KGConfig

    from deder_training.evaluation.deder_policy import DederPolicy, deder_kg_factory

    reader, _ = lexical_reader
    human = "heat the egg then leave it on the counter"
    for translate, task, after in ((True, human, "put a hot egg in countertop"), (False, human, human),
                                   (True, "put a cool egg in fridge", "put a cool egg in fridge")):
        reasoner = _Reasoner()
        policy = DederPolicy(reasoner, _Planner(), deder_kg_factory(KGConfig(encoder="lexical")),
                             translate_goal=translate, goal_reader=reader)
        policy.reset(task)
        assert policy.task == after and (policy.goal_reading is not None) == (after != task)
        policy.act("You are in the middle of a room. Looking quickly around you, you see a countertop 1.")
        assert reasoner.tasks == [after]  # Φ_R reads the goal from step 0 on


def test_goal_reader_is_a_serving_key_and_a_flag(lexical_reader, tmp_path: Path) -> None:
    from deder_kg_node.goal_reader import served_reader
    from deder_msgs_py.serving import Serving, ServingError

    from deder_training.cli import build_parser
    from deder_training.commands.eval_command import serving_overrides

    assert Serving().goal_reader == "rules" and served_reader(tmp_path, "rules") is None
    reader, _ = lexical_reader
    reader.save(tmp_path / "goal_reader")
    assert served_reader(tmp_path, "goal_reader").labels == reader.labels
    with pytest.raises(ValueError, match="no such folder"):
        served_reader(tmp_path, "elsewhere")
    with pytest.raises(ServingError, match="goal_reader"):
        Serving(goal_reader="")
    args = build_parser().parse_args(["eval", "--policy", "expert", "--goal-reader", str(tmp_path / "goal_reader")])
    assert serving_overrides(args)["goal_reader"] == str((tmp_path / "goal_reader").resolve())
    assert "goal reader" in Serving(goal_reader="goal_reader").describe()


def test_a_fine_tuned_reader_reads_its_rows_back_and_saves_its_encoder(tmp_path: Path) -> None:
    rows = _synthetic()
    reader, losses = finetune(rows, tmp_path / "reader", FinetuneConfig(epochs=30, batch=8, warmup=1, lr_heads=1e-2),
                              progress=False)
    assert losses[-1] < losses[0]
    assert [r.slots() for r in reader.read_many([r.text for r in rows])] == [r.slots for r in rows]
    folder = reader.save(tmp_path / "reader")
    assert (folder / "encoder" / "config.json").is_file() and json.loads((folder / "config.json").read_text())["encoder_dir"]
    again = GoalReader.load(folder)
    assert again.encoder_dir == folder / "encoder"
    assert again.read_many([r.text for r in rows]) == reader.read_many([r.text for r in rows])
    (folder / "encoder" / "config.json").unlink()
    with pytest.raises(ValueError, match="fine-tuned encoder"):
        GoalReader.load(folder)


def test_attach_names_the_reader_in_the_policys_serving_json(lexical_reader, tmp_path: Path, capsys) -> None:
    from deder_kg_node.graph import KGConfig
    from deder_msgs_py.serving import Serving, read_serving

    from deder_training.evaluation.policy_dir import goal_reader_of, write_kg_config, write_serving

    policy = tmp_path / "policy"
    for part in ("reasoner", "planner"):
        (policy / part).mkdir(parents=True)
    write_kg_config(policy, KGConfig(encoder="lexical"))
    write_serving(policy, Serving())
    reader, _ = lexical_reader
    reader.save(tmp_path / "reader")
    assert main(["goals", "attach", "--policy", str(policy), "--reader", str(tmp_path / "reader")]) == 0
    assert read_serving(policy).goal_reader == "goal_reader" and (policy / "goal_reader" / "weights.npz").is_file()
    assert goal_reader_of(policy, read_serving(policy)).labels == reader.labels
    assert main(["goals", "attach", "--policy", str(policy), "--reader", str(tmp_path / "none")]) == 1
    assert "no such folder" in capsys.readouterr().err and read_serving(policy).goal_reader == "goal_reader"


@needs_data
def test_the_alfred_recipe_trains_a_reader_and_its_policies_name_it(tmp_path: Path, monkeypatch) -> None:
    from deder_msgs_py.serving import Serving

    from deder_training.evaluation.policy_dir import export_policy, goal_reader_of, policy_parts
    from deder_training.pipeline import RunPaths, build_stages, goal_reader_stage
    from deder_training.pipeline_config import DataConfig, PipelineConfig

    split = tmp_path / "train"
    for trial in sorted(TRAIN.glob("*/*/traj_data.json"))[::900][:8]:
        dest = split / trial.parent.relative_to(TRAIN)
        dest.mkdir(parents=True)
        shutil.copy(trial, dest / "traj_data.json")
    procgen = PipelineConfig(out=str(tmp_path / "run"))
    assert procgen.serving().goal_reader == "rules" and "goal reader" not in [s.name for s, _ in build_stages(procgen)]
    config = PipelineConfig(out=str(tmp_path / "run"), data=DataConfig(tasks=f"alfred:{split}", goal_reader="heads"))
    assert config.serving().goal_reader == "goal_reader"
    assert "goal reader" in [s.name for s, _ in build_stages(config)]
    assert DataConfig(tasks=f"alfred:{split}", goal_reader="off").trains_reader is False
    paths = RunPaths(tmp_path / "run")
    out = paths.stage("goal_reader")
    out.mkdir(parents=True)
    goal_reader_stage(config, paths, out)
    assert json.loads((out / "metrics.json").read_text())["config"]["model"] == "heads"
    for part in ("reasoner", "planner"):
        (paths.seed_dir(0) / part / "final").mkdir(parents=True)
    policy = export_policy(paths.seed_dir(0), config.kg, config.serving(0),
                           reader=Path("..") / ".." / "goal_reader" / "reader")
    reader = goal_reader_of(policy, Serving(goal_reader="goal_reader"))
    assert reader.labels == GoalReader.load(out / "reader").labels
    # The aggregation rounds' rollouts and the eval stage read human instructions with the run's reader.
    from deder_training import pipeline
    from deder_training.pipeline_config import AggregationConfig

    assert pipeline.run_reader(procgen, paths) is None
    assert pipeline.run_reader(config, paths).labels == reader.labels
    rounds = replace(config, dagger=AggregationConfig(rounds=1))
    by_name = {s.name: s for s, _ in build_stages(rounds)}
    for name in ("aggregate (seed 0, round 1)", "eval"):
        assert paths.reader_dir in by_name[name].inputs, name
    seen = {}
    from deder_training.data import dagger
    from deder_training.evaluation import harness

    def factory(*args, **kwargs):
        seen["reader"] = kwargs.get("goal_reader")
        return "factory"

    monkeypatch.setattr(harness, "checkpoint_factory", factory)  # the rollouts themselves: test_dagger.py
    monkeypatch.setattr(dagger, "round_tasks", lambda *a, **k: [])
    monkeypatch.setattr(dagger, "build_round", lambda out, got, *a, **k: seen.setdefault("factory", got))
    pipeline.aggregate_stage(rounds, paths, 0, 1, policy_parts(paths.seed_dir(0), 0), tmp_path / "agg")
    assert seen["factory"] == "factory" and seen["reader"].labels == reader.labels


def test_goals_train_help_states_the_training_defaults(capsys) -> None:
    """``deder goals train --help`` reads its defaults from FinetuneConfig / HeadConfig, so a changed default
    cannot leave the help behind."""
    from dataclasses import replace

    from deder_training.cli import build_parser
    from deder_training.goals import goal_training

    def help_text() -> str:
        with pytest.raises(SystemExit):
            build_parser().parse_args(["goals", "train", "--help"])
        return " ".join(capsys.readouterr().out.split())

    text = help_text()
    assert f"finetune, default {goal_training.FinetuneConfig().epochs}" in text
    assert f"heads, default {goal_training.HeadConfig().epochs}" in text
    original = goal_training.FinetuneConfig
    try:
        goal_training.FinetuneConfig = lambda: replace(original(), epochs=7)
        assert "finetune, default 7" in help_text()
    finally:
        goal_training.FinetuneConfig = original
