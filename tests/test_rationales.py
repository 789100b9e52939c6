"""Rationale dataset construction with the oracle teacher: critic consistency, rejection of contradicting
rationales, MiniLM retrieval, crash-resume through the call cache, few-shot mode, bad input, the CLI."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from deder_msgs_py.prompts import QUERY_NAMES
from test_rationales_data import fixture_rows, real_expert_jsonl, write_rows

from deder_training.cli import main as deder_main
from deder_training.rationales import SEED_EXAMPLES, ExampleRetriever, RuleCritic, build_rationale_dataset
from deder_training.teachers import Teacher, TeacherReply, TeacherRequest
from deder_training.teachers.oracle_teacher import OracleTeacher, oracle_rationales

ACTION = QUERY_NAMES.index("next_action_type")
TARGET = QUERY_NAMES.index("target")


def _read(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


@pytest.fixture(scope="module")
def expert_jsonl(tmp_path_factory) -> Path:
    """Real D_exp rows from the expert builder when it exists, else the contract-format fixture."""
    folder = tmp_path_factory.mktemp("dexp")
    real = real_expert_jsonl(folder / "real", n_trajectories=2, seed=3)
    return real if real is not None else write_rows(folder / "fixture.jsonl", fixture_rows())


def test_oracle_rationales_pass_the_critic_on_every_expert_row(tmp_path):
    real = real_expert_jsonl(tmp_path, n_trajectories=24, seed=1)
    rows = _read(real) if real is not None else fixture_rows()
    critic = RuleCritic()
    for row in rows:
        rationales = oracle_rationales(row)
        assert len(rationales) == len(QUERY_NAMES) and all(r.strip() for r in rationales)
        verdict = critic.judge(row, rationales)
        assert verdict.accepted, (row["plan"], rationales, verdict.reason)


def test_oracle_phrases_are_short_and_observable():
    row = fixture_rows()[1]
    goal, state, history, subgoal, rtg, target, action = oracle_rationales(row)
    assert goal == "put a clean apple in fridge"
    assert state == "Apple On CounterTop; Agent At CounterTop; holding nothing"  # the KG's own spelling
    assert history == "GotoLocation CounterTop"
    assert (subgoal, rtg, target, action) == ("pick up apple", "clean apple, put apple in fridge",
                                              "Apple CounterTop", "PickupObject")


def test_seed_examples_are_nine_and_self_consistent():
    assert len(SEED_EXAMPLES) == 9
    assert len({e["task_type"] for e in SEED_EXAMPLES}) == 7  # every ALFRED task type is shown
    for example in SEED_EXAMPLES:
        assert RuleCritic().judge(example, example["rationales"]).accepted, example["task_id"]


@pytest.mark.parametrize(
    ("slot", "text", "why"),
    [(ACTION, "PutObject", "does not name 'PickupObject'"),
     (TARGET, "mug countertop", "does not name ['Apple']"),
     (TARGET, "apple fridge", "does not name ['CounterTop']"),
     (QUERY_NAMES.index("state"), "  ", "empty state")],
)
def test_rule_critic_rejects_rationales_that_contradict_the_plan(slot, text, why):
    row = fixture_rows()[1]  # PickupObject Apple CounterTop
    rationales = oracle_rationales(row)
    assert RuleCritic().judge(row, rationales).accepted
    rationales[slot] = text
    verdict = RuleCritic().judge(row, rationales)
    assert not verdict.accepted and why in verdict.reason


def test_rule_critic_accepts_plain_english_action_names():
    row = fixture_rows()[1]
    rationales = oracle_rationales(row)
    rationales[ACTION] = "pick up the apple"
    assert RuleCritic().judge(row, rationales).accepted
    rationales[ACTION] = "put it down"
    assert not RuleCritic().judge(row, rationales).accepted


def test_retrieval_returns_the_semantically_closest_examples():
    retriever = ExampleRetriever("minilm", SEED_EXAMPLES)
    ids = [e["task_id"] for e in SEED_EXAMPLES]
    # Paraphrases that share few words with the seed they belong to.
    warm = {"task": "warm up a potato and drop it in the trash bin.", "plan": "HeatObject Potato Microwave",
            "observation": "You arrive at loc 4. The microwave 1 is closed.", "history": []}
    light = {"task": "examine the book with the desklamp.", "plan": "ToggleObject DeskLamp",
             "observation": "You pick up the book 1 from the bed 1.", "history": []}
    assert ids[retriever.retrieve(warm, k=1)[0]] == "seed/pick_heat_then_place_in_recep"
    assert ids[retriever.retrieve(light, k=1)[0]] == "seed/look_at_obj_in_light"
    # The ranking is E(τ)ᵀE(c), best first.
    top = retriever.retrieve(warm, k=4)
    scores = retriever.scores(warm)
    assert list(top) == sorted(range(len(ids)), key=lambda i: -scores[i])[:4]
    # A retry searches a resampled pool and skips what was already tried.
    retry = retriever.retrieve(warm, k=2, attempt=1, seed=5, exclude=top[:2])
    assert len(retry) == 2 and not set(retry) & set(top[:2])


def test_retriever_pool_grows_with_accepted_rows():
    retriever = ExampleRetriever("lexical", SEED_EXAMPLES)
    row = {**fixture_rows()[3], "rationales": oracle_rationales(fixture_rows()[3])}
    retriever.add(row)
    assert len(retriever) == 10
    assert retriever.retrieve(row, k=1) == [9]  # the transition itself is now its own nearest example


def test_build_writes_dataset_manifest_and_rerun_costs_no_calls(tmp_path, expert_jsonl):
    out = build_rationale_dataset(expert_jsonl, tmp_path / "rtn", progress=False)
    rows = _read(out)
    manifest = json.loads((tmp_path / "rtn" / "manifest.json").read_text())
    summary = manifest["summary"]
    n_in = len(_read(expert_jsonl))
    assert summary["transitions"] == n_in and summary["accepted"] == len(rows) == n_in
    assert summary["calls"] == 7 * n_in and summary["cache_hits"] == 0
    assert manifest["teacher"]["kind"] == "oracle" and "not an LLM" in manifest["teacher"]["description"]
    assert manifest["critic"]["kind"] == "rule" and manifest["seed_examples"]["count"] == 9
    assert manifest["queries"][0] == "What is the goal of the task?"
    for row in rows:
        assert row["teacher"] == "oracle" and len(row["rationales"]) == 7 and row["retries"] == 0
    first = out.read_bytes()
    build_rationale_dataset(expert_jsonl, tmp_path / "rtn", progress=False)
    again = json.loads((tmp_path / "rtn" / "manifest.json").read_text())["summary"]
    assert again["calls"] == 0 and again["cache_hits"] == 7 * n_in
    assert out.read_bytes() == first


class _CrashAfter(Teacher):
    """Delegates to a real teacher and dies (like a killed process) after ``limit`` answered calls."""

    def __init__(self, inner: Teacher, limit: int | None) -> None:
        self.inner, self.limit, self.kind, self.issued = inner, limit, inner.kind, []

    @property
    def identity(self):
        return self.inner.identity

    def cache_material(self, request: TeacherRequest):
        return self.inner.cache_material(request)

    def complete(self, request: TeacherRequest) -> TeacherReply:
        if self.limit is not None and len(self.issued) >= self.limit:
            raise KeyboardInterrupt("simulated crash")
        self.issued.append(self.inner.cache_key(request))
        return self.inner.complete(request)


def test_resume_after_a_crash_reissues_no_cached_call(tmp_path):
    expert = write_rows(tmp_path / "dexp.jsonl", fixture_rows())
    crashing = _CrashAfter(OracleTeacher(), limit=17)
    with pytest.raises(KeyboardInterrupt):
        build_rationale_dataset(expert, tmp_path / "run", teacher=crashing, encoder="lexical", progress=False)
    assert not (tmp_path / "run" / "rationales.jsonl").exists()  # only the .partial was left behind
    resumed = _CrashAfter(OracleTeacher(), limit=None)
    out = build_rationale_dataset(expert, tmp_path / "run", teacher=resumed, encoder="lexical", progress=False)
    assert not set(resumed.issued) & set(crashing.issued)  # nothing asked twice
    assert len(resumed.issued) == 7 * 7 - 17  # and nothing lost
    clean = build_rationale_dataset(expert, tmp_path / "clean", encoder="lexical", progress=False)
    assert out.read_bytes() == clean.read_bytes()


def test_few_shot_mode_uses_fixed_examples_and_no_critic(tmp_path):
    expert = write_rows(tmp_path / "dexp.jsonl", fixture_rows()[:3])
    build_rationale_dataset(expert, tmp_path / "fs", config={"mode": "few-shot", "k": 2},
                            encoder="lexical", progress=False)
    manifest = json.loads((tmp_path / "fs" / "manifest.json").read_text())
    assert manifest["mode"] == "few-shot" and manifest["critic"]["kind"] == "none"
    assert manifest["summary"]["accepted"] == 3 and manifest["summary"]["retries"] == 0


def test_bad_input_lines_are_counted_rejections_not_crashes(tmp_path):
    rows = fixture_rows()[:2]
    broken = {k: v for k, v in rows[1].items() if k != "plan"}
    text = json.dumps(rows[0]) + "\n{not json\n" + json.dumps(broken) + "\n"
    expert = tmp_path / "dexp.jsonl"
    expert.write_text(text)
    out = build_rationale_dataset(expert, tmp_path / "rtn", encoder="lexical", progress=False)
    rejected = _read(tmp_path / "rtn" / "rejected.jsonl")
    assert len(_read(out)) == 1 and len(rejected) == 2
    assert "invalid JSON" in rejected[0]["reason"] and "missing key 'plan'" in rejected[1]["reason"]
    summary = json.loads((tmp_path / "rtn" / "manifest.json").read_text())["summary"]
    assert summary["rejected_by"] == {"invalid input": 2}


def test_llm_critic_with_oracle_teacher_needs_a_critic_llm(tmp_path):
    expert = write_rows(tmp_path / "dexp.jsonl", fixture_rows()[:1])
    with pytest.raises(ValueError, match="critic_teacher"):
        build_rationale_dataset(expert, tmp_path / "x", config={"critic": "llm"}, progress=False)


def test_cli_build(tmp_path, capsys):
    expert = write_rows(tmp_path / "dexp.jsonl", fixture_rows()[:4])
    code = deder_main(["rationales", "build", "--expert", str(expert), "--out", str(tmp_path / "cli"),
                       "--encoder", "lexical", "--limit", "3", "--no-progress"])
    printed = capsys.readouterr().out
    assert code == 0 and "3 transitions, 3 accepted" in printed and "not an LLM" in printed
    assert len(_read(tmp_path / "cli" / "rationales.jsonl")) == 3
    with pytest.raises(SystemExit):
        deder_main(["rationales", "build", "--expert", str(expert), "--out", str(tmp_path / "bad"),
                    "--k", "-1"])


def test_query_prompt_follows_eq1():
    from deder_training.rationales.queries import QUERIES, query_messages

    row, examples = fixture_rows()[2], list(SEED_EXAMPLES[:2])
    previous = oracle_rationales(row)[:3]
    messages = query_messages(examples, row, previous, 3)
    assert [m["role"] for m in messages] == ["system", "user", "assistant", "user", "assistant", "user"]
    assert messages[2]["content"] == examples[0]["rationales"][3]  # the example's answer to q_4
    current = messages[-1]["content"]
    assert row["plan"] in current and current.endswith(QUERIES[3])
    assert all(f"{QUERIES[j]} {previous[j]}" in current for j in range(3))  # {r_j}_{j<l}
    with pytest.raises(ValueError, match="earlier rationales"):
        query_messages(examples, row, previous[:1], 3)


def test_cli_reads_a_yaml_config(tmp_path, capsys):
    expert = write_rows(tmp_path / "dexp.jsonl", fixture_rows())
    config = tmp_path / "teacher.yaml"
    config.write_text("teacher:\n  kind: oracle\nrationales:\n  encoder: lexical\n  limit: 2\n")
    assert deder_main(["rationales", "build", "--expert", str(expert), "--out", str(tmp_path / "y"),
                       "--config", str(config), "--no-progress"]) == 0
    assert "2 transitions, 2 accepted" in capsys.readouterr().out
    config.write_text("teacher:\n  kind: oracle\n  temprature: 1\n")
    with pytest.raises(SystemExit, match="unknown teacher config keys"):
        deder_main(["rationales", "build", "--expert", str(expert), "--out", str(tmp_path / "z"),
                    "--config", str(config)])


def test_an_unusable_endpoint_trips_the_circuit_breaker_and_keeps_what_was_accepted(tmp_path):
    """The real openai teacher against a port nobody listens on (connection refused): after K transitions
    in a row fail, `deder rationales build` stops with one line naming the endpoint and the cause, exit 1,
    instead of rejecting all of D_exp one retry cycle at a time; replies received before stay cached."""
    import socket
    import subprocess
    import sys

    with socket.socket() as sock:  # a port that was free a moment ago: nothing answers there
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    expert = write_rows(tmp_path / "dexp.jsonl", fixture_rows())
    config = tmp_path / "teacher.yaml"
    config.write_text("teacher:\n  max_retries: 1\n  backoff_s: 0\n  timeout_s: 2\n")
    argv = [sys.executable, "-m", "deder_training.cli", "rationales", "build", "--expert", str(expert),
            "--out", str(tmp_path / "rtn"), "--teacher", "openai", "--model", "m", "--config", str(config),
            "--base-url", f"http://127.0.0.1:{port}/v1", "--max-consecutive-failures", "3", "--no-progress"]
    out = subprocess.run(argv, capture_output=True, text=True, timeout=300,
                         env={**__import__("os").environ, "DEDER_DEBUG": "0"})
    assert out.returncode == 1, out.stderr
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith("deder rationales: error: teacher openai") and "Traceback" not in out.stderr
    assert f"127.0.0.1:{port}" in last and "3 transitions in a row" in last and "ConnectionError" in last
    assert len(fixture_rows()) > 3  # it stopped early, not after rejecting every transition
    assert (tmp_path / "rtn" / "teacher_cache.sqlite").exists()


@pytest.mark.parametrize(("rejected_by", "names"), [
    ({"teacher error": 5, "critic": 1}, "--base-url"),
    ({"critic": 6}, "--critic rule"),
    ({"invalid input": 6}, "deder data build"),
])
def test_an_empty_d_rtn_names_its_dominant_cause(rejected_by, names):
    from deder_training.rationales.build import empty_dataset_message

    message = empty_dataset_message({"transitions": 6, "rejected_by": rejected_by})
    assert message.startswith("D_Rtn is empty: all 6 transitions rejected") and names in message
    assert sum(hint in message for hint in ("--base-url", "--critic rule", "deder data build")) == 1


def test_rationales_build_on_unreadable_input_fails_naming_the_input(tmp_path):
    """Every D_exp line unreadable: exit 1 with one line saying the input is not a D_exp, files kept."""
    import subprocess
    import sys

    expert = tmp_path / "dexp.jsonl"
    expert.write_text('{"not": "a transition"}\n[1, 2]\n')
    argv = [sys.executable, "-m", "deder_training.cli", "rationales", "build", "--expert", str(expert),
            "--out", str(tmp_path / "rtn"), "--no-progress"]
    out = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert out.returncode == 1, out.stdout + out.stderr
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith("deder rationales: error: D_Rtn is empty: all 2 transitions rejected"), out.stderr
    assert "deder data build" in last and "Traceback" not in out.stderr
    assert (tmp_path / "rtn" / "rejected.jsonl").read_text().count("invalid input") == 2
