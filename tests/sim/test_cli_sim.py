"""``deder sim fidelity`` and ``deder sim games`` through the real CLI entry point."""

from __future__ import annotations

import json

from sim_helpers import DATA, needs_data

from deder_training.cli import main


@needs_data()
def test_sim_fidelity_cli_prints_counts(capsys):
    assert main(["sim", "fidelity", "--data", str(DATA), "--limit", "3"]) == 0
    out = capsys.readouterr().out
    assert "episodes 6 (loaded 6); won at the same step 6" in out


@needs_data()
def test_sim_games_cli_reports_rejections(capsys):
    assert main(["sim", "games", "--data", str(DATA), "--split", "valid_seen"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["valid_seen"]["loaded"] == 140 and report["valid_seen"]["rejected"] == 47


def test_sim_games_cli_bad_folder(tmp_path, capsys):
    assert main(["sim", "games", "--data", str(tmp_path)]) == 2
    assert "is not a folder" in capsys.readouterr().out
