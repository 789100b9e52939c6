"""`make lint` passes: ruff over the whole tree with the settings in pyproject.toml (the import contract,
its other half, is tests/test_layering.py)."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_finds_nothing_in_the_tree() -> None:
    ruff = Path(sys.executable).with_name("ruff")
    if not ruff.exists():
        ruff = shutil.which("ruff")
    if ruff is None:
        pytest.skip("ruff is not installed (make setup installs it from requirements.txt)")
    done = subprocess.run([str(ruff), "check", "src", "training", "tests", "benchmarks", "tools"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
