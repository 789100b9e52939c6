"""Pipeline stages resume: a finished stage is skipped, a changed input or config reruns it."""

import json

from deder_training.stages import Stage, is_done, run_stage


def _stage(tmp_path, calls, config=None, inputs=()):
    def run(out):
        calls.append(out)
        (out / "result.txt").write_text("built")

    return Stage(name="demo", config=config or {"a": 1}, inputs=tuple(inputs), run=run)


def test_finished_stage_is_skipped(tmp_path):
    calls = []
    out = tmp_path / "demo"
    assert run_stage(_stage(tmp_path, calls), out, log=lambda _: None)
    assert not run_stage(_stage(tmp_path, calls), out, log=lambda _: None)
    assert len(calls) == 1
    marker = json.loads((out / "stage.json").read_text())
    assert marker["config"] == {"a": 1} and len(marker["outputs_sha256"]) == 64


def test_changed_config_or_input_reruns(tmp_path):
    calls = []
    src = tmp_path / "input.txt"
    src.write_text("v1")
    out = tmp_path / "demo"
    run_stage(_stage(tmp_path, calls, inputs=[src]), out, log=lambda _: None)
    src.write_text("v2")
    assert not is_done(_stage(tmp_path, calls, inputs=[src]), out)
    assert run_stage(_stage(tmp_path, calls, inputs=[src]), out, log=lambda _: None)
    assert run_stage(_stage(tmp_path, calls, config={"a": 2}, inputs=[src]), out, log=lambda _: None)
    assert len(calls) == 3


def test_interrupted_stage_is_not_marked_done(tmp_path):
    out = tmp_path / "demo"

    def crash(_out):
        raise RuntimeError("killed")

    stage = Stage(name="demo", config={}, inputs=(), run=crash)
    try:
        run_stage(stage, out, log=lambda _: None)
    except RuntimeError:
        pass
    assert not is_done(stage, out)


def test_a_changed_config_starts_over_but_an_interrupted_run_resumes(tmp_path):
    """Checkpoints left by another config are cleared; those of the same config are kept for resuming."""
    out = tmp_path / "demo"
    seen = []

    def run_keeping(out_dir):
        seen.append(sorted(p.name for p in out_dir.iterdir()))
        (out_dir / "checkpoint").write_text("partial")
        raise RuntimeError("killed")

    for config in ({"steps": 600}, {"steps": 600}, {"steps": 2000}):
        try:
            run_stage(Stage(name="demo", config=config, inputs=(), run=run_keeping), out, log=lambda _: None)
        except RuntimeError:
            pass
    assert seen[0] == ["stage.started.json"]
    assert seen[1] == ["checkpoint", "stage.started.json"]  # same config: resume from the checkpoint
    assert seen[2] == ["stage.started.json"]  # other config: its checkpoint is gone
    calls = []
    run_stage(_stage(tmp_path, calls, config={"a": 1}), out, log=lambda _: None)
    (out / "extra.txt").write_text("from a=1")
    run_stage(_stage(tmp_path, calls, config={"a": 2}), out, log=lambda _: None)
    assert not (out / "extra.txt").exists() and not (out / "stage.started.json").exists()
