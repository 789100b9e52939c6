"""Time to build the default datasets (D_exp 312 + categories 312/528/1415/58) and to evaluate the expert
over all four categories; also the expert on the 140 solvable ALFWorld valid_seen games when present.

Run: ``.venv/bin/python benchmarks/bench_datasets.py [--out DIR] [--seeds 0 1 2]``
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from deder_msgs_py.serving import DEFAULT_MAX_STEPS

from deder_training.data.categories import build_and_save, load_categories
from deder_training.data.expert_dataset import build_expert_dataset, run_expert_episode
from deder_training.evaluation.harness import evaluate_categories, make_policy_factory

GAMES = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "alfworld" / "json_2.1.1" / "valid_seen"


def alfworld_games() -> None:
    """The expert on every solvable valid_seen game: SR and mean plan steps (50-step cap)."""
    from deder_training.sim.alfred_traj import load_trajectory, replay_plan
    from deder_training.sim.alfworld_games import TaskRejected, load_game
    from deder_training.sim.env import AlfredEnv

    steps, alfred, won, n, equal, near, alfred_won = [], [], 0, 0, 0, 0, 0
    t0 = time.perf_counter()
    for game in sorted(GAMES.glob("*/*/game.tw-pddl")):
        try:
            task = load_game(game)
        except TaskRejected:
            continue
        n += 1
        ep = run_expert_episode(task, max_steps=DEFAULT_MAX_STEPS)
        won += ep.won
        steps.append(ep.steps)
        try:  # ALFRED's own expert plan for the same trial (same pddl_params goal)
            plan = load_trajectory(game.parent / "traj_data.json").expert_plan
        except TaskRejected:
            continue
        alfred.append(len([p for p in plan if p != "End"]))
        equal += alfred[-1] == ep.steps
        near += abs(alfred[-1] - ep.steps) <= 2
        alfred_won += replay_plan(AlfredEnv(task, max_steps=DEFAULT_MAX_STEPS, executor="oracle"), plan)[0]
    print(f"ALFWorld valid_seen: expert won {won}/{n} ({100 * won / max(n, 1):.1f}%), mean "
          f"{statistics.fmean(steps):.2f} steps, {time.perf_counter() - t0:.1f} s "
          "(ALFWorld's hand-coded expert: 118/140, 16.8 steps)")
    print(f"ALFRED expert plans for the same trials: mean {statistics.fmean(alfred):.2f} steps; equal length "
          f"{equal}/{len(alfred)}, within ±2 {near}/{len(alfred)}; grounded by our executor they reach the "
          f"goal in {alfred_won}/{len(alfred)}")


def main() -> None:
    """Build, evaluate, print timings."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, help="where to write (default: a temporary folder)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="evaluation seeds (default 0)")
    args = parser.parse_args()
    root = args.out or Path(tempfile.mkdtemp(prefix="bench_datasets_"))
    t0 = time.perf_counter()
    jsonl = build_expert_dataset(root / "expert")
    t1 = time.perf_counter()
    cat_dir = build_and_save(root / "categories", jsonl)
    t2 = time.perf_counter()
    cats = load_categories(cat_dir)
    t3 = time.perf_counter()
    evaluate_categories(make_policy_factory("expert"), cats, root / "eval", seeds=args.seeds,
                        config={"policy": "expert"})
    t4 = time.perf_counter()
    episodes = sum(len(v) for v in cats.values()) * len(args.seeds)
    print(f"D_exp (312 trajectories): {t1 - t0:.1f} s")
    print(f"categories ({', '.join(f'{k} {len(v)}' for k, v in cats.items())}): {t2 - t1:.1f} s")
    print(f"expert evaluation, {episodes} episodes: {t4 - t3:.1f} s ({episodes / (t4 - t3):.0f} episodes/s)")
    if GAMES.exists():
        alfworld_games()
    print(f"outputs in {root}")


if __name__ == "__main__":
    main()
