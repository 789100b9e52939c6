"""Resumable pipeline stages: each stage writes into its own folder and marks completion with a
``stage.json`` holding the stage's config and the hashes of its inputs and outputs, so a rerun skips
every finished stage whose inputs are unchanged and redoes the rest."""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from deder_msgs_py.hashing import sha256_file

MARKER = "stage.json"
#: Written when a stage starts: an interrupted run with the same fingerprint resumes in place, one with
#: another fingerprint (a changed config or input) starts over in an emptied folder.
STARTED = "stage.started.json"


def sha256_tree(path: Path) -> str:
    """Hash of a file or of every file under a folder (relative names and bytes), marker excluded."""
    path = Path(path)
    if path.is_file():
        return sha256_file(path)
    digest = hashlib.sha256()
    for file in sorted(p for p in path.rglob("*") if p.is_file() and p.name not in (MARKER, STARTED)):
        digest.update(str(file.relative_to(path)).encode())
        digest.update(sha256_file(file).encode())
    return digest.hexdigest()


def config_hash(config: dict) -> str:
    """Stable hash of a JSON-serialisable config."""
    return hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()


@dataclass
class Stage:
    """One step of the pipeline: ``run(out_dir)`` builds everything under ``out_dir``."""

    name: str
    config: dict
    inputs: tuple[Path, ...]
    run: Callable[[Path], None]
    parallel: bool = False
    """Run by every data-parallel worker (the training loops); the others run on the main process alone."""

    def fingerprint(self) -> dict:
        return {
            "config_sha256": config_hash(self.config),
            # Keyed by the last two path parts, so a moved output root still resumes.
            "inputs": {f"{p.parent.name}/{p.name}": sha256_tree(p) for p in self.inputs},
        }


def is_done(stage: Stage, out_dir: Path) -> bool:
    """True when ``out_dir`` holds a finished run of ``stage`` with the same config and inputs."""
    return _fingerprint_in(out_dir / MARKER) == stage.fingerprint()


def _fingerprint_in(path: Path):
    """The fingerprint recorded in a marker file, or None when there is none (or it is unreadable)."""
    try:
        return json.loads(path.read_text()).get("fingerprint")
    except (OSError, json.JSONDecodeError, AttributeError):
        return None


def run_stage(stage: Stage, out_dir: Path, log: Callable[[str], None] = print, team=None) -> bool:
    """Run ``stage`` unless already done; returns True when it ran. The marker is written last.

    ``team`` (deder_training.learning.workers.Workers, several processes): every worker runs a parallel stage
    between barriers, the main process alone clears the folder and writes the markers.
    """
    main = team is None or team.main
    sync = team.barrier if team is not None else (lambda: None)
    done = is_done(stage, out_dir)
    sync()  # nobody changes the folder before every worker has read whether it is done
    if done:
        log(f"[{stage.name}] done already, skipping ({out_dir})")
        return False
    fingerprint = stage.fingerprint()
    if main:
        out_dir.mkdir(parents=True, exist_ok=True)
        recorded = [_fingerprint_in(out_dir / name) for name in (MARKER, STARTED)]
        if any(r is not None and r != fingerprint for r in recorded):
            # Another config or input made what is here: resuming from its checkpoints would mix the two.
            log(f"[{stage.name}] config or inputs changed: clearing {out_dir}")
            shutil.rmtree(out_dir)
            out_dir.mkdir(parents=True)
        (out_dir / MARKER).unlink(missing_ok=True)
        (out_dir / STARTED).write_text(json.dumps({"fingerprint": fingerprint}, sort_keys=True, default=str))
        log(f"[{stage.name}] running -> {out_dir}")
    sync()
    start = time.perf_counter()
    stage.run(out_dir)
    elapsed = time.perf_counter() - start
    sync()  # every worker's part is finished (and the main process's files written) before the marker
    if main:
        record = {
            "stage": stage.name,
            "config": stage.config,
            "fingerprint": stage.fingerprint(),
            "outputs_sha256": sha256_tree(out_dir),
            "seconds": round(elapsed, 2),
        }
        (out_dir / MARKER).write_text(json.dumps(record, indent=2, sort_keys=True, default=str))
        (out_dir / STARTED).unlink(missing_ok=True)
        log(f"[{stage.name}] finished in {elapsed:.1f} s")
    return True
