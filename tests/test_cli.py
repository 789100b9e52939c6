"""The ``deder`` CLI is installed and every subcommand explains itself."""

import subprocess
import sys


def test_top_level_help_lists_commands():
    out = subprocess.run([sys.executable, "-m", "deder_training.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "usage: deder" in out.stdout


def test_pipeline_rejects_bad_values_with_one_line_and_no_traceback(tmp_path, capsys):
    import torch

    from deder_training.cli import main

    cases = [(["--dagger-beta", "2"], "dagger_beta must be in [0, 1]"),
             (["--dagger-rounds", "-1"], "dagger_rounds must be >= 0"),
             (["--tasks", "alfred:"], "task source must be 'procgen' or 'alfred:DIR'"),
             (["--device", "tpu"], "device must be")]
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

    from deder_training.commands import pipeline as command
    from deder_training.pipeline import PRESETS, PipelineConfig

    parser = argparse.ArgumentParser()
    command.register(parser.add_subparsers())
    config = lambda *argv: command._config(parser.parse_args(["pipeline", *argv]), PipelineConfig)  # noqa: E731
    default = config()
    assert default == PipelineConfig() and default.dagger_rounds == 0 and default.constrained == "on"
    long = config("--preset", "long")
    assert long.dagger_rounds == PRESETS["long"]["dagger_rounds"] == 1
    assert long.dagger_fresh_tasks == 312 and long.eval_rounds is True
    assert long.reasoner_steps == default.reasoner_steps  # a preset changes only what it names
    mixed = config("--preset", "long", "--dagger-rounds", "0", "--dagger-fresh-tasks", "5")
    assert (mixed.dagger_rounds, mixed.dagger_fresh_tasks, mixed.eval_rounds) == (0, 5, True)
    assert config("--dagger-rounds", "2").dagger_rounds == 2
