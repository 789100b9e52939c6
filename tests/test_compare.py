"""deder compare on tiny budgets: every row of the harness trains or plays, each switch reaches the model
it ablates, rows share their data, finished rows are never recomputed, and the tables are written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from deder_msgs_py.prompts import QUERY_NAMES

from deder_training.commands.compare_command import base_config, parse_overrides
from deder_training.compare import methods, row_harness, tables
from deder_training.evaluation.rationale_views import RationaleView

TINY = {"data.n_trajectories": 4, "max_steps": 4, "threads": 1, "kg.encoder": "lexical",
        "eval.category_sizes": {"train": 2, "seen": 2, "unseen_spatial": 2, "unseen_environment": 2},
        "train.reasoner_steps": 2, "train.planner_steps": 2, "train.copy_pretrain_steps": 1, "train.batch_size": 2,
        "train.progress": False}


def test_rationale_views_blank_the_left_out_slots() -> None:
    full = [f"r{i}" for i in range(len(QUERY_NAMES))]
    assert RationaleView()(full) == full
    assert RationaleView(omit=1)(full) == ["r0", "", "r2", "r3", "r4", "r5", "r6"]
    assert RationaleView(first=2)(full) == ["r0", "r1", "", "", "", "", ""]
    assert RationaleView.parse("omit:state") == RationaleView(omit=1) and RationaleView.parse("first:3").first == 3
    assert RationaleView.parse(RationaleView(omit=6).name) == RationaleView(omit=6)
    for bad in ("omit:mood", "first:0", "first:8", "drop:1"):
        with pytest.raises(ValueError):
            RationaleView.parse(bad)


def test_selection_brings_the_row_a_view_plays_and_refuses_unknown_rows() -> None:
    assert [m.name for m in methods.select(["first-2"], [])] == ["deder", "first-2"]
    everything = methods.select(["deder", *methods.BASELINES, "attribution"], ["all"])
    on_any_teacher = {name for name, m in methods.METHODS.items() if not m.teachers}  # scotd, scott, few-shot: an LLM
    assert {m.name for m in everything} == on_any_teacher and everything[0].name == "deder"
    assert "end2end" not in methods.ABLATIONS and not set(methods.ATTRIBUTION) & set(methods.ABLATIONS)
    assert [m.name for m in methods.select(["end2end-afford"], [])] == ["end2end", "end2end-afford"]
    assert [m.name for m in methods.select(["rules-only"], [])] == ["deder", "rules-only"]  # deder's tasks
    assert [m.name for m in methods.select(["llm-planner", "zsp"], [])] == ["deder", "zsp", "llm-planner"]
    assert [m.name for m in methods.select(["saycan"], [])] == ["deder", "saycan"]  # it plays deder's tasks
    assert "no-kg" in methods.ABLATIONS and "no-kg-lcon" in methods.ABLATIONS
    with pytest.raises(ValueError, match="unknown method"):
        methods.select(["deder"], ["no-such-row"])
    assert parse_overrides(["eval.limit=3", "kg.encoder=lexical"]) == {"eval.limit": 3, "kg.encoder": "lexical"}
    with pytest.raises(ValueError, match="--set"):
        base_config("default", {"train.no_such_field": 1}, [0])


@pytest.mark.slow
def test_every_row_runs_on_a_tiny_budget_and_resumes(tmp_path) -> None:
    from deder_reasoner_node.modeling_reasoner import ReasoningPolicy

    torch.set_num_threads(1)
    out = tmp_path / "cmp"
    base = base_config("default", TINY, [0])
    # zsp and llm-planner: test_compare_language_planners.py; scotd, scott, few-shot need an LLM teacher
    # (test_distill_baselines.py).
    elsewhere = {"zsp", "llm-planner"}
    rows = [m for m in methods.select(["deder", *methods.BASELINES, "attribution"], ["all"]) if m.name not in elsewhere]
    logs: list[str] = []
    lm = row_harness.LMSettings(limit=1)  # SmolLM2 plays one task per category
    done = row_harness.run_rows(rows, base, out, timing_tasks=1, log=logs.append, lm=lm)
    assert set(done) == {name for name, m in methods.METHODS.items() if not m.teachers} - elsewhere
    from deder_training.data.categories import load_categories
    from deder_training.evaluation.harness import category_hash, spread_subset

    deder_tasks = load_categories(out / "rows" / "deder" / "categories")  # SayCan plays one of each of them
    assert done["saycan"]["lm"].startswith("SmolLM2")
    assert done["saycan"]["data_sha256"] == {c: category_hash(spread_subset(t, 1)) for c, t in deder_tasks.items()}
    assert all(r["n_tasks"] == 1 for r in done["saycan"]["results"].values())
    assert done["saycan-rules"]["lm"].startswith("SmolLM2")  # SayCan over what the rules leave, the same tasks
    assert {c: r["n_tasks"] for c, r in done["saycan-rules"]["results"].items()} == {c: 1 for c in deder_tasks}
    # Every trained row after the first shares the first one's data stages.
    for name in ("no-lcon", "iterative", "no-psi-c", "no-psi-g", "no-psi", "psi-a"):
        assert (out / "rows" / name / "kg").is_symlink()
        assert done[name]["data_sha256"] == done["deder"]["data_sha256"]
    # − KG builds its own Φ_R input (the raw history), on the same D_exp and D_Rtn and the same tasks.
    for name in ("no-kg", "no-kg-lcon"):
        assert not (out / "rows" / name / "kg").is_symlink() and done[name]["data_sha256"] == done["deder"]["data_sha256"]
        records = [json.loads(line) for line in (out / "rows" / name / "kg" / "records.jsonl").read_text().splitlines()]
        assert records and all(" -> " in r["subgraph"] or r["step"] == 0 for r in records)
        assert not any(" On " in r["subgraph"] and r["subgraph"].count(";") > 3 for r in records)  # no triples
    policy_kg = json.loads((out / "rows" / "no-kg" / "seed0" / "policy" / "kg_config.json").read_text())
    assert policy_kg["reasoner_input"] == "history"  # evaluation plays it with the history too
    from deder_planner_node.modeling_planner import PlanningPolicy

    end2end = PlanningPolicy.from_pretrained(out / "rows" / "end2end" / "seed0" / "planner" / "final")
    assert end2end.config.inputs == "observations" and not (out / "rows" / "end2end" / "kg").is_symlink()
    # Each switch reached the Φ_R it ablates.
    def reasoner(name):
        return ReasoningPolicy.from_pretrained(out / "rows" / name / "seed0" / "reasoner" / "final")

    assert reasoner("no-lcon").config.contrastive_weight == 0.0 and reasoner("deder").config.contrastive_weight > 0
    assert reasoner("no-kg-lcon").config.contrastive_weight == 0.0
    metrics = json.loads((out / "rows" / "no-lcon" / "seed0" / "reasoner" / "reasoner" / "metrics.json").read_text())
    assert all(m["loss"] == pytest.approx(m["l_rtn"]) for m in metrics)  # L_Con weighs nothing
    assert {reasoner(n).config.psi for n in ("no-psi-c", "no-psi-g", "no-psi", "psi-a")} == {"gated", "causal", "none", "plain"}
    assert reasoner("iterative").config.mode == "iterative"
    params = {n: {k.split(".")[0] for k, _ in reasoner(n).named_parameters()} for n in ("deder", "no-psi")}
    assert params["deder"] - params["no-psi"]  # Ψ's parameters are gone with Ψ
    # The view rows play deder's policy, with their view, on the same tasks.
    for name in ("omit-state", "first-1"):
        assert done[name]["policy_of"] == "deder" and done[name]["view"] == methods.METHODS[name].view.name
        report = json.loads((out / "rows" / name / "eval" / "results.json").read_text())
        assert report["config"]["rationale_view"] == done[name]["view"]
        assert report["data_sha256"] == done["deder"]["data_sha256"]
    # The attribution rows: the same tasks and seeds, each with its rule set recorded.
    from deder_msgs_py.rule_registry import RULE_NAMES

    for name in ("rules-only", "deder-no-rules", "deder-no-rules-free", "deder-afford", "end2end-afford", "expert"):
        report = json.loads((out / "rows" / name / "eval" / "results.json").read_text())
        assert report["data_sha256"] == done["deder"]["data_sha256"], name
        on = [k for k in RULE_NAMES if report["config"]["serving"][k]]
        assert on == {"rules-only": list(RULE_NAMES), "deder-afford": ["afford"], "end2end-afford": ["afford"],
                      "expert": list(RULE_NAMES)}.get(name, []), name
        assert report["config"]["serving"]["constrained"] == (name != "deder-no-rules-free")
    # Four steps are too few for the expert to search and finish here; it plays every task without an error.
    expert_episodes = [json.loads(line) for line in
                       (out / "rows" / "expert" / "eval" / "episodes.jsonl").read_text().splitlines()]
    deder_episodes = (out / "rows" / "deder" / "eval" / "constrained" / "episodes.jsonl").read_text().splitlines()
    assert len(expert_episodes) == len(deder_episodes)
    assert all(e["policy_errors"] == 0 and e["plans"] for e in expert_episodes)
    assert all(row["inference_ms"]["steps"] > 0 and row["inference_ms"]["median"] > 0 for row in done.values())
    written = tables.write_outputs(done, out)
    table4 = written["table4"].read_text()
    assert all(methods.METHODS[n].label in table4 for n in ("deder", "iterative", "no-psi", "psi-a"))
    assert all(label in written["table3"].read_text() for label in ("− L_Con", "− KG", "− KG & L_Con"))
    assert "SayCan (SmolLM2" in written["table1"].read_text() and "End2End" in written["table1"].read_text()
    assert "rationales 1..6" in written["figure4"].read_text()
    assert all(methods.METHODS[n].label in written["attribution"].read_text() for n in methods.ATTRIBUTION)
    assert "95 % interval" in written["attribution"].read_text() and "deder − rules-only" in written["attribution"].read_text()
    summary = json.loads(written["json"].read_text())
    assert summary["rows"]["no-lcon"]["config_sha256"] == done["no-lcon"]["config_sha256"]
    assert written["png"].stat().st_size > 0
    # A rerun recomputes nothing; a changed recipe for one row recomputes that row and the rows it feeds.
    again: list[str] = []
    row_harness.run_rows(rows, base, out, timing_tasks=1, log=again.append, lm=lm)
    assert sum("finished already" in line for line in again) == len(rows)
    changed = [m for m in rows if m.name in ("no-lcon", "omit-goal")]
    changed[0] = methods.Method("no-lcon", "− L_Con", ("table3",), {"train.reasoner.contrastive_weight": 0.0,
                                                                      "train.reasoner_steps": 3})
    third: list[str] = []
    row_harness.run_rows([methods.METHODS["deder"], *changed], base, out, timing_tasks=1, log=third.append, lm=lm)
    assert [line.split(":")[0] for line in third if line.startswith("[compare]") and "running ->" in line] == [
        "[compare] no-lcon"]


@pytest.mark.slow
def test_end2end_overfits_a_three_task_set(tmp_path) -> None:
    """End2End (one GPT-2 from the task and the raw history to the plan, no rationales) learns to play the
    three tasks it was trained on, and plays them without a Φ_R."""
    from deder_training.data.categories import load_categories
    from deder_training.evaluation.harness import evaluate, make_policy_factory

    torch.set_num_threads(1)
    recipe = {**TINY, "data.n_trajectories": 3, "max_steps": 30, "train.planner_steps": 200, "train.planner_batch_size": 16,
              "eval.category_sizes": {"train": 3, "seen": 1, "unseen_spatial": 1, "unseen_environment": 1}}
    row = methods.METHODS["end2end"]
    done = row_harness.run_rows([row], base_config("default", recipe, [0]), tmp_path, timing_tasks=1)
    assert done["end2end"]["results"]["train"]["sr_mean"] >= 66.0, done["end2end"]["results"]["train"]
    factory = make_policy_factory(str(tmp_path / "rows" / "end2end" / "seed0" / "policy"), {"constrained": True})
    tasks = load_categories(tmp_path / "rows" / "end2end" / "categories")["train"]
    reasoner = factory(tasks[0], 0).reasoner  # one Φ_R object behind every episode of the factory
    reasoner.generate_batch = None  # End2End never asks Φ_R for a rationale: a call would be an error
    result = evaluate(factory, tasks, seeds=[0], max_steps=30)
    assert sum(e.policy_errors for e in result.episodes) == 0 and result.summary()["sr_mean"] >= 66.0


def test_tables_print_the_median_and_the_mean_step_time():
    # A planner that writes its whole plan on one step is fast on the rest: the mean tells it apart.
    result = {"sr_mean": 50.0, "sr_std": 0.0, "gc_mean": 60.0, "gc_std": 0.0}
    row = {"label": "LLM-Planner", "tables": ["table1"], "seeds": [0], "results": {"seen": result},
           "inference_ms": {"median": 1.6, "mean": 5414.2, "steps": 40}, "lm": "SmolLM2", "limit_per_category": 2}
    text = tables.markdown({"llm-planner": row}, "table1")
    header, rule, line = text.splitlines()[2:5]
    assert header.count("|") == rule.count("|") == line.count("|")
    assert line.endswith("| 1.6 | 5414.2 |") and "– | –" in line  # categories without results stay blank


GAMES = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "alfworld" / "json_2.1.1" / "valid_seen"


@pytest.mark.slow
@pytest.mark.skipif(not GAMES.is_dir(), reason="needs ../shared/data")
def test_rows_play_alfworld_games_once_without_retraining(tmp_path) -> None:
    """--games: a trained row, a run-time view row and a language planner play the games of a split with
    the policy of their row (the same results as evaluate_games on that policy), into row.json and a table
    under each paper table; a rerun plays nothing, another description plays only the games again."""
    import shutil

    from deder_training.compare.row_games import GamesSettings
    from deder_training.evaluation.games_eval import evaluate_games
    from deder_training.evaluation.harness import checkpoints_factory
    from deder_training.evaluation.rationale_views import RationaleView
    from deder_training.sim.alfworld_games import load_split

    torch.set_num_threads(1)
    split = tmp_path / "valid_seen"
    for i, game in enumerate(sorted(GAMES.glob("*/*/game.tw-pddl"))[:6]):
        shutil.copytree(game.parent, split / f"task{i}" / "trial")
    n_games = len(load_split(split)[0])
    assert n_games >= 3
    out = tmp_path / "cmp"
    base = base_config("default", TINY, [0])
    rows = methods.select(["deder", "saycan", "first-1"], [])
    settings = GamesSettings((str(split),), ("human",), max_steps=4)
    lm = row_harness.LMSettings(limit=1)
    logs: list[str] = []
    done = row_harness.run_rows(rows, base, out, timing_tasks=1, log=logs.append, lm=lm, games=settings)
    name = "valid_seen (human)"
    for row, expected in (("deder", n_games), ("first-1", n_games), ("saycan", 1)):
        played = done[row]["games"]["valid_seen"]
        assert played["results"][name]["n_tasks"] == expected and played["n_games"] == expected, row
        assert json.loads((out / "rows" / row / "row.json").read_text())["games"] == done[row]["games"]
    # The view row played deder's policy with its view: the same figures as evaluate_games gives it.
    parts = row_harness._policy_parts(row_harness.row_config(methods.METHODS["deder"], base, out))
    for row, view in (("deder", None), ("first-1", RationaleView(first=1))):
        factory = checkpoints_factory(parts, base.kg, constrained=True, view=view)
        direct = evaluate_games(factory, split, tmp_path / f"direct-{row}", ("human",), (0,), 4)["results"][name]
        assert done[row]["games"]["valid_seen"]["results"][name] == direct, row
    written = tables.write_outputs(done, out)
    table1 = written["table1"].read_text()
    assert "On real ALFWorld games" in table1 and f"{name} SR" in table1 and f"{name}: 1 games (a row's limit)" in table1
    assert json.loads(written["json"].read_text())["rows"]["deder"]["games"] == done["deder"]["games"]
    # A rerun (in two processes: that changes no result) plays nothing; templated descriptions too replay
    # the games of every row, and retrain nothing.
    again: list[str] = []
    workers = base_config("default", {**TINY, "eval.workers": 2}, [0])
    row_harness.run_rows(rows, workers, out, timing_tasks=1, log=again.append, lm=lm, games=settings)
    assert sum("finished already, skipping" in line for line in again) == 3
    assert sum("games valid_seen finished already" in line for line in again) == 3
    assert not any("playing" in line or "running ->" in line for line in again)
    both = GamesSettings((str(split),), ("templated", "human"), max_steps=4)
    third: list[str] = []
    redone = row_harness.run_rows(rows, base, out, timing_tasks=1, log=third.append, lm=lm, games=both)
    assert sum("playing the valid_seen games" in line for line in third) == 3
    assert not any("running ->" in line for line in third)
    assert set(redone["deder"]["games"]["valid_seen"]["results"]) == {"valid_seen (templated)", name}
    assert redone["deder"]["games"]["valid_seen"]["results"][name] == done["deder"]["games"]["valid_seen"]["results"][name]


def test_games_settings_refuse_a_bad_split_before_any_row_runs(tmp_path) -> None:
    from deder_training.compare.row_games import GamesSettings

    with pytest.raises(ValueError, match="not a folder of ALFWorld games"):
        GamesSettings((str(tmp_path / "nowhere"),)).check()
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no loadable ALFWorld games"):
        GamesSettings((str(tmp_path / "empty"),)).check()
    with pytest.raises(ValueError, match="--games-descriptions"):
        GamesSettings((), ("poetry",)).check()
    with pytest.raises(ValueError, match="one folder name"):
        GamesSettings((str(tmp_path / "a" / "x"), str(tmp_path / "b" / "x"))).check()
