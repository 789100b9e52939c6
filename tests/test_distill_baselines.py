"""The dataset-construction switches of deder compare's SCoTD, SCOTT and Few-shot rows, on SmolLM2 (the
local teacher, in-process) and tiny budgets: sampled rationale sets (SCoTD), contrastive decoding and
counterfactual rows (SCOTT), fixed examples without a critic (Few-shot), and their refusals."""

from __future__ import annotations

import json
import random
from typing import Any

import pytest
import torch
from test_rationales_data import fixture_rows, write_rows

from deder_training.rationales import build_rationale_dataset
from deder_training.rationales.construction import perturbed_plans
from deder_training.rationales.queries import query_messages, transition_text
from deder_training.rationales.rationale_config import RationaleConfig
from deder_training.rationales.seed_examples import SEED_EXAMPLES
from deder_training.teachers import Teacher, TeacherReply, TeacherRequest, make_teacher

TEACHER = {"kind": "local", "max_new_tokens": 4, "threads": 2}  # both cores: the suite runs one test at a time


class Recording(Teacher):
    """A teacher that passes every request to ``inner`` and keeps it."""

    def __init__(self, inner: Teacher) -> None:
        self.inner, self.requests = inner, []
        self.kind, self.contrastive, self.deterministic = inner.kind, inner.contrastive, inner.deterministic

    @property
    def identity(self) -> dict[str, Any]:
        return self.inner.identity

    def complete(self, request: TeacherRequest) -> TeacherReply:
        self.requests.append(request)
        return self.inner.complete(request)


@pytest.fixture(scope="module")
def smollm2():
    teacher = make_teacher(TEACHER)  # sets torch's threads; inference repeats itself at one count
    yield teacher
    teacher.close()
    torch.set_num_threads(1)


def _read(path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_construction_switches_check_their_values() -> None:
    for bad in (
        {"samples": 0},
        {"samples": 3},
        {"decoding": "beam"},
        {"temperature": -1.0},
        {"decoding": "contrastive", "samples": 2, "temperature": 0.7},
    ):
        with pytest.raises(ValueError):
            RationaleConfig(**bad)
    assert RationaleConfig().changed() == {} and RationaleConfig(samples=3, temperature=0.7).changed() == {
        "samples": 3,
        "temperature": 0.7,
    }


def test_the_oracle_refuses_the_switches_that_need_an_llm(tmp_path) -> None:
    expert = write_rows(tmp_path / "dexp.jsonl", fixture_rows()[:2])
    for config, what in (
        ({"samples": 3, "temperature": 0.7}, "need an LLM teacher"),
        ({"counterfactual": True}, "need an LLM teacher"),
        ({"decoding": "contrastive"}, "token log-probabilities"),
    ):
        with pytest.raises(ValueError, match=what):
            build_rationale_dataset(expert, tmp_path / "rtn", config=config, encoder="lexical", progress=False)


def test_perturbed_plans_are_other_plans_of_the_episode() -> None:
    rows = fixture_rows()
    plans = perturbed_plans(rows, seed=0)
    episode = {r["plan"] for r in rows}
    for row in rows:
        wrong = plans[f"{row['task_id']}/{row['episode']}/{row['step']}"]
        assert wrong in episode and wrong != row["plan"]
    assert plans == perturbed_plans(rows, seed=0) and plans != perturbed_plans(rows, seed=1)
    assert perturbed_plans(rows[:1]) == {"fixture/clean_apple/0/0": ""}  # nothing else to pick: SCOTT's empty answer


@pytest.mark.slow
def test_scotd_samples_three_rows_per_state_reproducibly(tmp_path, smollm2) -> None:
    expert = write_rows(tmp_path / "dexp.jsonl", fixture_rows()[:1])
    config = {"mode": "few-shot", "k": 1, "samples": 3, "temperature": 0.7, "seed": 5}
    recording = Recording(smollm2)
    out = build_rationale_dataset(expert, tmp_path / "a", TEACHER, config, teacher=recording, progress=False)
    rows = _read(out)
    assert [r["sample"] for r in rows] == [0, 1, 2] and len({r["step"] for r in rows}) == 1
    assert {(q.temperature, q.sample) for q in recording.requests} == {(0.7, s) for s in range(3)}
    assert len({q.seed for q in recording.requests}) == 3  # each sample its own seed
    assert len({smollm2.cache_key(q) for q in recording.requests}) == 3 * 7  # the sample is in every key
    assert len({tuple(r["rationales"]) for r in rows}) > 1, rows  # sampled, not three greedy replays
    again = build_rationale_dataset(expert, tmp_path / "b", TEACHER, config, teacher=smollm2, progress=False)
    assert again.read_bytes() == out.read_bytes()  # same seed, no cache shared: the same samples


@pytest.mark.slow
def test_few_shot_asks_with_the_fixed_examples_and_no_critic(tmp_path, smollm2) -> None:
    expert = write_rows(tmp_path / "dexp.jsonl", fixture_rows()[1:3])
    recording = Recording(smollm2)
    build_rationale_dataset(
        expert,
        tmp_path / "fs",
        TEACHER,
        {"mode": "few-shot", "k": 2, "critic": "llm"},
        teacher=recording,
        progress=False,
    )
    manifest = json.loads((tmp_path / "fs" / "manifest.json").read_text())
    assert manifest["critic"]["kind"] == "none" and manifest["summary"]["accepted"] == 2
    assert all(q.purpose.startswith("query:") for q in recording.requests)  # no critic call
    assert len(recording.requests) == 2 * 7
    shown = [transition_text(e) for e in SEED_EXAMPLES[:2]]
    for q in recording.requests:  # the same two seed examples before every transition and query
        users = [m["content"] for m in q.messages if m["role"] == "user"][:-1]
        assert [u.rsplit("\nQuestion:", 1)[0] for u in users] == shown


@pytest.mark.slow
def test_contrastive_decoding_takes_the_argmax_of_the_score_difference(smollm2) -> None:
    from deder_training.teachers.local_teacher import contrastive_decode
    from deder_training.teachers.oracle_teacher import oracle_rationales

    row = fixture_rows()[1]
    earlier = oracle_rationales(row)[:5]  # the target query (the 6th): it names the plan's objects
    gold = query_messages(SEED_EXAMPLES[:1], row, earlier, 5)
    wrong = query_messages(SEED_EXAMPLES[:1], {**row, "plan": "GotoLocation Fridge"}, earlier, 5)
    encode = smollm2._encode
    ids, contrast = encode(gold)["input_ids"], encode(wrong)["input_ids"]
    model = smollm2.model
    with torch.inference_mode():
        chosen = contrastive_decode(model, ids, contrast, 1.0, 6, set())
        assert len(chosen) == 6
        greedy, differs = [], False
        for i, token in enumerate(chosen):  # recomputed without the KV cache, step by step
            prefix = torch.tensor([chosen[:i]], dtype=ids.dtype)
            lp = torch.log_softmax(model(torch.cat([ids, prefix], 1)).logits[0, -1].float(), -1)
            lq = torch.log_softmax(model(torch.cat([contrast, prefix], 1)).logits[0, -1].float(), -1)
            assert token == int((lp - lq).argmax())
            differs |= token != int(lp.argmax())
            greedy.append(int(lp.argmax()))
    assert differs, (chosen, greedy)  # contrast changed at least one choice of plain greedy decoding


@pytest.mark.slow
def test_scott_writes_contrastive_and_counterfactual_rows(tmp_path, smollm2) -> None:
    rows = fixture_rows()
    expert = write_rows(tmp_path / "dexp.jsonl", rows)
    recording = Recording(smollm2)
    config = {"mode": "few-shot", "k": 1, "decoding": "contrastive", "counterfactual": True, "limit": 1}
    out = build_rationale_dataset(expert, tmp_path / "rtn", TEACHER, config, teacher=recording, progress=False)
    written = _read(out)
    factual = [r for r in written if not r.get("counterfactual")]
    counterfactual = [r for r in written if r.get("counterfactual")]
    assert [r["plan"] for r in factual] == [rows[0]["plan"]] and len(counterfactual) == 1
    wrong = perturbed_plans(rows)
    for row in counterfactual:
        assert row["expert_plan"] == rows[row["step"]]["plan"] != row["plan"]
        assert row["plan"] == wrong[f"fixture/clean_apple/0/{row['step']}"]
    assert all(q.contrast is not None and q.temperature == 0 for q in recording.requests)
    # The factual prompt names the expert's plan and contrasts the perturbed one; the counterfactual the reverse.
    first = [q for q in recording.requests if f"Next plan: {rows[0]['plan']}" in q.messages[-1]["content"]]
    assert first and any(f"Next plan: {wrong['fixture/clean_apple/0/0']}" in q.contrast[-1]["content"] for q in first)


def test_counterfactual_rows_train_the_planner_only(tmp_path) -> None:
    """Φ_R never sees a counterfactual row; Φ_P learns its perturbed plan from its own (teacher) rationales,
    and Φ_R's generated rationales everywhere else."""
    from deder_training.learning import distill
    from deder_training.teachers.oracle_teacher import oracle_rationales

    torch.set_num_threads(1)
    rows = [
        {**r, "subgraph": f"Agent At {r['oracle']['location'] or 'Room'}", "rationales": oracle_rationales(r)}
        for r in fixture_rows()
    ]
    rng = random.Random(0)
    counterfactual = [
        {
            **r,
            "plan": "OpenObject Fridge",
            "expert_plan": r["plan"],
            "counterfactual": True,
            "rationales": [f"cf {rng.random():.3f}"] * 7,
        }
        for r in rows[:3]
    ]
    records = rows + counterfactual
    config = distill.DistillConfig(
        size="tiny", reasoner_steps=1, copy_pretrain_steps=0, planner_steps=1, batch_size=2, progress=False, seed=0
    )
    reasoner = distill.train_reasoning_policy(records, config)
    assert reasoner.provenance[1]["n_records"] == str(len(rows))
    assert reasoner.provenance[1]["records_sha256"] == distill.records_hash(rows)
    planner = distill.train_planning_policy(records, reasoner, config)
    assert planner.provenance[1]["n_records"] == str(len(records))
    expected = distill.generate_rationales(reasoner, rows, progress=False) + [r["rationales"] for r in counterfactual]
    assert planner.provenance[1]["rationales_sha256"] == distill.records_hash([{"r": r} for r in expected])


def test_the_construction_rows_refuse_the_oracle(tmp_path) -> None:
    from test_compare import TINY

    from deder_training.commands.compare_command import base_config
    from deder_training.compare import methods, row_harness

    for name in ("few-shot", "scotd", "scott"):
        with pytest.raises(ValueError, match="--set teacher.kind=local"):
            row_harness.run_rows(methods.select([name], []), base_config("default", TINY, [0]), tmp_path)
    with pytest.raises(ValueError, match=r"\['scott'\].*token log-probabilities"):
        methods.check_teacher(methods.select(["scotd", "scott"], []), "openai")
    assert "few-shot" not in methods.ABLATIONS and not {"scotd", "scott", "few-shot"} & set(methods.PLANNED)


@pytest.mark.slow
def test_scotd_scott_and_few_shot_rows_run_end_to_end(tmp_path, smollm2, monkeypatch) -> None:
    """The three rows through deder compare's harness on SmolLM2 (one transition of D_Rtn each; the model
    loaded once for all of them) and a tiny training budget; each switch reaches the data it changes."""
    from test_compare import TINY

    from deder_training.commands.compare_command import base_config
    from deder_training.compare import methods, row_harness, tables
    from deder_training.rationales import build

    monkeypatch.setattr(build, "make_teacher", lambda config: smollm2)
    recipe = {
        **TINY,
        "teacher.kind": "local",
        "teacher.max_new_tokens": 3,
        "rationales.limit": 1,
        "rationales.k": 1,
        "rationales.encoder": "lexical",
    }
    out = tmp_path / "cmp"
    rows = methods.select(["scotd", "scott"], ["few-shot"])
    done = row_harness.run_rows(rows, base_config("default", recipe, [0]), out, timing_tasks=1, log=lambda _: None)
    assert set(done) == {"scotd", "scott", "few-shot"}

    def records(name):
        return _read(out / "rows" / name / "kg" / "records.jsonl")

    def provenance(name, part):
        return json.loads((out / "rows" / name / "seed0" / part / "final" / "data_hashes.json").read_text())

    manifest = json.loads((out / "rows" / "few-shot" / "rationales" / "manifest.json").read_text())
    assert manifest["mode"] == "few-shot" and manifest["critic"]["kind"] == "none"
    assert manifest["teacher"]["kind"] == "local" and len(records("few-shot")) == 1
    scotd = records("scotd")
    assert [r["sample"] for r in scotd] == [0, 1, 2] and len({(r["episode"], r["step"]) for r in scotd}) == 1
    assert (
        json.loads((out / "rows" / "scotd" / "rationales" / "manifest.json").read_text())["config"]["temperature"]
        == 0.7
    )
    scott = records("scott")
    assert [bool(r.get("counterfactual")) for r in scott] == [False, True] and scott[0]["plan"] != scott[1]["plan"]
    assert provenance("scott", "reasoner")["n_records"] == "1"  # Φ_R: the factual row only
    assert provenance("scott", "planner")["n_records"] == "2"  # Φ_P: and the counterfactual one
    assert provenance("scotd", "reasoner")["n_records"] == "3"
    written = tables.write_outputs(done, out)
    assert "Few-shot" in written["table2"].read_text()
    assert all(label in written["table1"].read_text() for label in ("SCoTD", "SCOTT"))
