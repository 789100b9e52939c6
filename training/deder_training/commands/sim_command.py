"""``deder sim``: check the symbolic simulator against real ALFWorld data.

``deder sim fidelity`` replays every real engine transcript in the simulator and prints the match counts;
``deder sim games`` loads every ALFWorld game of a split and reports how many load and why others don't.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

DEFAULT_DATA = Path(os.environ.get("DEDER_DATA", Path(__file__).resolve().parents[3].parent / "shared" / "data"))


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``sim fidelity`` and ``sim games``."""
    p = subparsers.add_parser("sim", help="check the simulator against real ALFWorld games and transcripts",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="sim_command", metavar="{fidelity,games}", required=True)
    fid = sub.add_parser("fidelity", help="replay every engine transcript step and count matches",
                         description="Replay data/alfworld/transcripts/{valid_seen,valid_train}.jsonl on the same "
                         "games and count: won at the same step, exact observation text, same objects named.")
    fid.add_argument("--data", type=Path, default=DEFAULT_DATA,
                     help=f"shared data folder holding alfworld/ (default {DEFAULT_DATA}; env DEDER_DATA)")
    fid.add_argument("--limit", type=int, help="replay only the first N transcripts of each split")
    fid.add_argument("--json", action="store_true", help="print the full report (with mismatches) as JSON")
    fid.set_defaults(func=run_fidelity)
    games = sub.add_parser("games", help="load every ALFWorld game and count rejections by reason",
                           description="Load <data>/alfworld/json_2.1.1/<split>/*/*/game.tw-pddl with load_game.")
    games.add_argument("--data", type=Path, default=DEFAULT_DATA, help="shared data folder holding alfworld/")
    games.add_argument("--split", action="append", help="split(s) to load (default valid_seen and valid_train)")
    games.add_argument("--allow-unsolvable", action="store_true",
                       help="also load games the engine marks solvable=false")
    games.set_defaults(func=run_games)


def run_fidelity(args: argparse.Namespace) -> int:
    """``deder sim fidelity``: exit 0 when every episode is won at the engine's step, else 1."""
    from deder_training.sim.fidelity import main  # noqa: PLC0415 - keep `deder --help` fast

    report = main(args.data, limit=args.limit, as_json=args.json)
    return 0 if report.won_same_step == report.episodes else 1


def run_games(args: argparse.Namespace) -> int:
    """``deder sim games``: print loaded / rejected counts per split."""
    from deder_training.sim.alfworld_games import load_split  # noqa: PLC0415

    summary = {}
    for split in args.split or ["valid_seen", "valid_train"]:
        root = args.data / "alfworld" / "json_2.1.1" / split
        if not root.is_dir():
            print(f"error: {root} is not a folder; pass --data")
            return 2
        tasks, rejected = load_split(root, allow_unsolvable=args.allow_unsolvable)
        summary[split] = {"loaded": len(tasks), "rejected": sum(rejected.values()), "reasons": dict(rejected)}
    print(json.dumps(summary, indent=2))
    return 0
