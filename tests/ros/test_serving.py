"""The robot serves what is scored: a policy trained and exported here plays, through the ROS graph under
``deder up --sim`` with no serving flag, the very plans ``deder eval --policy`` scores, plan for plan; a
changed serving.json changes both alike."""

from __future__ import annotations

import json
import random
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from deder_training.ros.graph_client import ros_env

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny pipeline run (one training seed, a few steps of Φ_R and Φ_P): its exported policy."""
    import torch
    from deder_kg_node.graph import KGConfig

    from deder_training.pipeline import PipelineConfig, run_pipeline
    from deder_training.pipeline_config import DataConfig, EvalConfig, default_train

    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("serving") / "run"
    config = PipelineConfig(
        out=str(out), data=DataConfig(n_trajectories=6), max_steps=5, threads=1,
        eval=EvalConfig(category_sizes={"train": 2, "seen": 3, "unseen_spatial": 2, "unseen_environment": 2}),
        train=replace(default_train(), reasoner_steps=3, planner_steps=3, batch_size=2, copy_pretrain_steps=2),
        kg=KGConfig(encoder="lexical"),
    )
    run_pipeline(config, log=lambda _line: None)
    return out


def _cli(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "deder_training.cli", *args], env=env, capture_output=True,
                          text=True, timeout=400)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


def _both(run: Path, tmp: Path) -> tuple[list[list[str]], list[list[str]], dict, str]:
    """(plans of `deder eval`, plans of `deder up --sim`, up's result file, up's stdout) on the run's three
    seen tasks, evaluation seed 0."""
    policy, env = run / "seed0" / "policy", ros_env(random.randint(101, 232))
    tmp.mkdir()
    scored = _cli(["eval", "--policy", str(policy), "--categories", str(run / "categories"), "--category", "seen",
                   "--seeds", "0", "--out", str(tmp / "eval")], env)
    assert f"deder eval: serving {policy.resolve()}:" in scored.stdout
    played = [json.loads(line)["plans"] for line in (tmp / "eval" / "episodes.jsonl").read_text().splitlines()]
    up = _cli(["up", "--checkpoint", str(policy), "--sim", "--categories", str(run / "categories"),
               "--category", "seen", "--tasks", "3", "--seed", "0", "--out", str(tmp / "up.json")], env)
    result = json.loads((tmp / "up.json").read_text())
    return played, [e["plans"] for e in result["episodes"]], result, up.stdout


def test_up_sim_serves_the_plans_eval_scores_and_serving_json_changes_both(trained_run: Path, tmp_path: Path) -> None:
    policy = trained_run / "seed0" / "policy"
    serving = json.loads((policy / "serving.json").read_text())
    assert serving["constrained"] is True and serving["max_steps"] == 5  # the pipeline's scored configuration
    assert serving["seeds"] == {"data": 0, "train": 0, "eval": [0]}
    scored = json.loads((trained_run / "eval" / "constrained" / "results.json").read_text())
    assert scored["config"]["serving"] == {**serving, "seeds": {}}  # what the pipeline scored is what it exported

    evaluated, through_ros, result, stdout = _both(trained_run, tmp_path / "as_exported")
    assert len(evaluated) == 3 and all(evaluated)
    assert through_ros == evaluated  # plan for plan, with no flag but the policy folder
    assert result["serving"] == serving and result["serving_overrides"] == {}
    assert "grammar, " in stdout and "rules all" in stdout and "overrides: none" in stdout

    (policy / "serving.json").write_text(json.dumps({**serving, "constrained": False}))  # free decoding
    evaluated_free, through_ros_free, result, stdout = _both(trained_run, tmp_path / "free")
    assert through_ros_free == evaluated_free  # both follow the file
    assert evaluated_free != evaluated
    assert result["serving"]["constrained"] is False and "free decoding" in stdout
