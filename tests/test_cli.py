"""The ``deder`` CLI is installed and every subcommand explains itself."""

import subprocess
import sys

import pytest


def test_top_level_help_lists_commands():
    out = subprocess.run([sys.executable, "-m", "deder_training.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "usage: deder" in out.stdout


def test_pipeline_rejects_bad_values_with_one_line_and_no_traceback(tmp_path, capsys, monkeypatch):
    import torch

    for name in ("DEDER_TEACHER_MODEL", "OPENAI_MODEL", "DEDER_TEACHER_BASE_URL", "OPENAI_BASE_URL"):
        monkeypatch.delenv(name, raising=False)
    from deder_training.cli import main

    cases = [(["--dagger-beta", "2"], "beta must be in [0, 1], got 2.0 (--dagger-beta)"),
             (["--dagger-rounds", "-1"], "rounds must be >= 0, got -1 (--dagger-rounds)"),
             (["--tasks", "alfred:"], "task source must be 'procgen' or 'alfred:DIR'"),
             (["--device", "tpu"], "device must be"),
             (["--max-steps", "0"], "max_steps must be >= 1"),
             (["--eval-limit", "-5"], "limit must be >= 0, got -5 (--eval-limit)"),
             (["--train-size", "-3"], "category_sizes must be >= 1"),
             (["--train-seeds", "1", "1"], "distinct seeds"),
             (["--checkpoint-every", "0"], "save_every must be >= 1, got 0 (--checkpoint-every)"),
             (["--teacher", "openai", "--teacher-base-url", "http://127.0.0.1:9/v1"], "needs a model name"),
             (["--teacher", "openai", "--teacher-model", "m"], "needs a base URL"),
             (["--rationale-weight", "state"], "expects NAME=W pairs"),
             (["--threads", "many"], "threads must be a positive integer or 'auto'"),
             (["--rationale-weight", "mood=2"], "unknown rationales ['mood']")]
    if not torch.cuda.is_available():
        cases.append((["--device", "cuda"], "sees no CUDA device"))
    for extra, message in cases:
        assert main(["pipeline", "--out", str(tmp_path / "run"), *extra]) == 2, extra
        err = capsys.readouterr().err
        assert err.startswith("deder pipeline: error: ") and message in err and err.count("\n") == 1, err
        assert not (tmp_path / "run").exists()
    # A data folder that does not exist: the same one line from the real process, and exit 1.
    out = subprocess.run([sys.executable, "-m", "deder_training.cli", "pipeline", "--out", str(tmp_path / "run"),
                          "--tasks", f"alfred:{tmp_path / 'nowhere'}"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and "deder pipeline: error: ALFRED folder not found" in out.stderr
    assert "Traceback" not in out.stderr


def test_eval_and_up_on_a_missing_path_end_in_one_error_line(tmp_path):
    missing = str(tmp_path / "no_such_policy")
    for argv, name in ((["eval", "--policy", missing], "eval"), (["up", "--checkpoint", missing], "up")):
        out = subprocess.run([sys.executable, "-m", "deder_training.cli", *argv], capture_output=True, text=True,
                             timeout=120, env={**__import__("os").environ, "DEDER_DEBUG": "0"})
        assert out.returncode == 1, (argv, out.stderr)
        assert out.stderr.strip().splitlines() == [out.stderr.strip()] and "Traceback" not in out.stderr
        assert out.stderr.startswith(f"deder {name}: error: ") and "no_such_policy" in out.stderr


def test_pipeline_preset_long_sets_an_aggregation_round_and_explicit_flags_win():
    import argparse

    from deder_training.commands import pipeline_command as command
    from deder_training.pipeline import PRESETS, PipelineConfig

    parser = argparse.ArgumentParser()
    command.register(parser.add_subparsers())
    config = lambda *argv: command._config(parser.parse_args(["pipeline", *argv]), PipelineConfig)  # noqa: E731
    default = config()
    assert default == PipelineConfig() and default.dagger.rounds == 0 and default.eval.constrained == "on"
    long = config("--preset", "long")
    assert long.dagger.rounds == PRESETS["long"]["dagger.rounds"] == 1
    assert long.dagger.fresh_tasks == 312 and long.eval.rounds is True
    assert long.train == default.train  # a preset changes only what it names
    mixed = config("--preset", "long", "--dagger-rounds", "0", "--dagger-fresh-tasks", "5")
    assert (mixed.dagger.rounds, mixed.dagger.fresh_tasks, mixed.eval.rounds) == (0, 5, True)
    assert config("--dagger-rounds", "2").dagger.rounds == 2
    assert config("--checkpoint-every", "25").train.save_every == 25
    assert default.train.reasoner.ground_task is False and config("--ground-task").train.reasoner.ground_task is True
    weighted = config("--rationale-weight", "state=0.3", "plan_history=0.25")
    assert weighted.train.reasoner.rationale_weights == (1.0, 0.3, 0.25, 1.0, 1.0, 1.0, 1.0)
    assert default.train.reasoner.rationale_weights is None
    with pytest.raises(ValueError, match="unknown rationales"):
        config("--rationale-weight", "mood=2")


def test_pipeline_passes_the_openai_teacher_flags_and_environment_through(monkeypatch):
    from deder_training.pipeline import PipelineConfig, build_stages
    from deder_training.teachers import make_teacher
    from deder_training.teachers.teacher_config import TeacherConfig

    monkeypatch.setenv("OPENAI_MODEL", "served-from-env")
    monkeypatch.setenv("OPENAI_BASE_URL", "http://127.0.0.1:9/v1")
    config = PipelineConfig(out="unused", teacher=TeacherConfig(kind="openai", concurrency=3))
    teacher = make_teacher(config.teacher)
    assert teacher.config.model == "served-from-env" and teacher.base_url == "http://127.0.0.1:9/v1"
    assert teacher.concurrency == 3
    flags = PipelineConfig(out="unused", teacher=TeacherConfig(kind="openai", model="m", base_url="http://h:1/v1"))
    assert make_teacher(flags.teacher).base_url == "http://h:1/v1"
    stage = {s.name: s for s, _ in build_stages(flags)}["rationales"]
    assert stage.config == {"kind": "openai", "model": "m", "wave": 4, "max_new_tokens": 24, "critic_max_new_tokens": 4}
    assert {s.name: s for s, _ in build_stages(config)}["rationales"].config["model"] == "served-from-env"
    assert "h:1" not in str(stage.config)  # the model identifies the replies, the URL does not


def _deder(*argv: str, env: dict | None = None) -> subprocess.CompletedProcess:
    import os

    return subprocess.run([sys.executable, "-m", "deder_training.cli", *argv], capture_output=True, text=True,
                          timeout=120, env={**os.environ, "DEDER_DEBUG": "0", **(env or {})})


def test_nonsense_values_are_refused_before_any_work(tmp_path):
    cases = [(("eval", "--policy", "expert", "--max-steps", "0"), "--max-steps: must be a positive integer"),
             (("eval", "--policy", "expert", "--limit", "-5"), "--limit: must be an integer >= 0"),
             (("games", "--policy", "expert", "--split", str(tmp_path), "--max-steps", "-1"), "--max-steps"),
             (("data", "build", "--out", str(tmp_path / "d"), "--n", "0"), "--n: must be a positive integer"),
             (("bag", "record", "--out", str(tmp_path / "b"), "--tasks", "x"), "--tasks: must be an integer"),
             (("compare", "--out", str(tmp_path / "c"), "--games", str(tmp_path / "nowhere")),
              "is not a folder of ALFWorld games"),
             (("compare", "--out", str(tmp_path / "c"), "--games", str(tmp_path), "--games-max-steps", "0"),
              "--games-max-steps: must be a positive integer")]
    for argv, message in cases:
        out = _deder(*argv)
        assert out.returncode == 2, (argv, out.stderr)
        assert message in out.stderr and "Traceback" not in out.stderr, (argv, out.stderr)
        assert out.stderr.strip().splitlines()[-1].startswith("deder "), out.stderr
    for argv in (("eval", "--policy", "expert", "--seeds", "0", "0", "--out", str(tmp_path / "e")),
                 ("games", "--policy", "expert", "--split", str(tmp_path), "--seeds", "3", "3")):
        out = _deder(*argv)  # repeated seeds would report a fake spread over seeds
        assert out.returncode == 1 and "--seeds must name distinct values; [" in out.stderr, out.stderr
        assert out.stderr.count("\n") == 1 and "Traceback" not in out.stderr
    assert not (tmp_path / "e").exists() and not (tmp_path / "d").exists() and not (tmp_path / "c").exists()


def test_debug_flag_shows_the_traceback(tmp_path):
    missing = str(tmp_path / "no_such_policy")
    quiet = _deder("eval", "--policy", missing)
    assert quiet.returncode == 1 and "Traceback" not in quiet.stderr
    for argv in (("--debug", "eval", "--policy", missing), ("eval", "--policy", missing, "--debug")):
        loud = _deder(*argv)
        assert loud.returncode != 0 and "Traceback" in loud.stderr and "no_such_policy" in loud.stderr, argv


def test_a_bad_kg_config_names_the_file_and_the_unknown_field(tmp_path):
    from deder_kg_node.graph import KGConfig
    from deder_msgs_py.serving import Serving, write_serving

    policy = tmp_path / "policy"
    for part in ("reasoner", "planner"):
        (policy / part).mkdir(parents=True)
        (policy / part / "config.json").write_text("{}")
    write_serving(policy, Serving())
    for text, message in (('{"top_k": 4, "bogus_field": 1}', "unknown KGConfig fields ['bogus_field']"),
                          ('{"delta": "high"}', "invalid KGConfig"), ("{not json", "corrupt JSON"),
                          ("[1, 2]", "expected a JSON object")):
        (policy / "kg_config.json").write_text(text)
        out = _deder("eval", "--policy", str(policy), "--out", str(tmp_path / "e"))
        assert out.returncode == 1 and "Traceback" not in out.stderr, out.stderr
        assert str(policy / "kg_config.json") in out.stderr and message in out.stderr, out.stderr
    config = KGConfig(top_k=7, pinned=("Task", "At"))
    assert KGConfig.from_dict(config.to_dict()) == config  # the JSON form round-trips


def test_auto_threads_take_the_free_cores():
    import os

    from deder_training.learning.threads import busy_cores, free_cores, resolve_threads

    busy = busy_cores(0.05)  # sampled from /proc/stat: a share of the machine's cores
    assert busy is None or 0.0 <= busy <= (os.cpu_count() or 1) + 0.01

    assert free_cores(load=0.1, cores=2) == 2  # a quiet machine
    assert free_cores(load=1.2, cores=2) == 1  # one core kept busy by another process
    assert free_cores(load=7.0, cores=2) == 1 and free_cores(load=0.0, cores=16) == 16
    assert 1 <= resolve_threads("auto") and resolve_threads(3) == 3 and resolve_threads("2") == 2
    for bad in (0, -1, "lots", True):
        try:
            resolve_threads(bad)
        except ValueError as err:
            assert "positive integer or 'auto'" in str(err)
        else:
            raise AssertionError(bad)


def test_docs_and_launch_files_name_only_deder_commands_that_exist():
    import re
    from pathlib import Path

    from deder_training.cli import build_parser

    parser = build_parser()
    commands = set(next(a for a in parser._actions if a.dest == "command").choices)
    root = Path(__file__).resolve().parents[1]
    docs = [root / "README.md", *root.glob("docs/*.md")]
    code = [*root.glob("src/*/launch/*.py"), *root.glob("src/*/*/*.py"), *root.glob("training/deder_training/**/*.py")]
    named = {(f.name, m) for f in docs for m in re.findall(r"`deder ([a-z]+)", f.read_text())}
    named |= {(f.name, m) for f in code for m in re.findall(r"deder ([a-z]+)", f.read_text())}
    unknown = sorted((f, m) for f, m in named if m not in commands)
    assert not unknown, unknown
