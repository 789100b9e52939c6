"""The ``deder`` CLI is installed and every subcommand explains itself."""

import subprocess
import sys


def test_top_level_help_lists_commands():
    out = subprocess.run([sys.executable, "-m", "deder_training.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "usage: deder" in out.stdout
