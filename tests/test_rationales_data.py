"""D_exp rows for the rationale tests: a hand-made trajectory in the docs/CONTRACTS.md format, and real
rows from the expert dataset builder when it is installed."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from deder_training.rationales.dataset_io import validate_row

ROOM = (
    "You are in the middle of a room. Looking quickly around you, you see a cabinet 2, a cabinet 1, "
    "a countertop 1, a fridge 1, a microwave 1, a sinkbasin 1, and a stoveburner 1.\n\n"
    "Your task is to: put a clean apple in fridge."
)
# (observation before acting, plan, oracle fields) for each step of one clean-and-place episode.
_STEPS: list[tuple[str, str, dict[str, Any]]] = [
    (ROOM, "GotoLocation CounterTop",
     {"location": "", "holding": "", "relevant": [], "subgoal": "find apple",
      "remaining": ["pick up apple", "clean apple", "put apple in fridge"],
      "target_object": "", "target_receptacle": "CounterTop"}),
    ("You arrive at loc 3. On the countertop 1, you see a apple 1, a knife 1, and a mug 1.",
     "PickupObject Apple CounterTop",
     {"location": "CounterTop", "holding": "", "relevant": [["Apple", "on", "CounterTop"]],
      "subgoal": "pick up apple", "remaining": ["clean apple", "put apple in fridge"],
      "target_object": "Apple", "target_receptacle": "CounterTop"}),
    ("You pick up the apple 1 from the countertop 1.", "GotoLocation SinkBasin",
     {"location": "CounterTop", "holding": "Apple", "relevant": [], "subgoal": "clean apple",
      "remaining": ["put apple in fridge"], "target_object": "", "target_receptacle": "SinkBasin"}),
    ("You arrive at loc 9. On the sinkbasin 1, you see nothing.", "CleanObject Apple SinkBasin",
     {"location": "SinkBasin", "holding": "Apple", "relevant": [], "subgoal": "clean apple",
      "remaining": ["put apple in fridge"], "target_object": "Apple", "target_receptacle": "SinkBasin"}),
    ("You clean the apple 1 using the sinkbasin 1.", "GotoLocation Fridge",
     {"location": "SinkBasin", "holding": "Apple", "relevant": [], "subgoal": "put apple in fridge",
      "remaining": [], "target_object": "", "target_receptacle": "Fridge"}),
    ("You arrive at loc 5. The fridge 1 is closed.", "OpenObject Fridge",
     {"location": "Fridge", "holding": "Apple", "relevant": [], "subgoal": "put apple in fridge",
      "remaining": [], "target_object": "", "target_receptacle": "Fridge"}),
    ("You open the fridge 1. The fridge 1 is open. In it, you see a egg 1.", "PutObject Apple Fridge",
     {"location": "Fridge", "holding": "Apple", "relevant": [["Egg", "in", "Fridge"]],
      "subgoal": "put apple in fridge", "remaining": [], "target_object": "Apple",
      "target_receptacle": "Fridge"}),
]


def fixture_rows(task_id: str = "fixture/clean_apple", episode: int = 0) -> list[dict[str, Any]]:
    """One episode of D_exp rows in the contract's exact format."""
    rows, history = [], []
    for step, (observation, plan, oracle) in enumerate(_STEPS):
        rows.append({
            "task_id": task_id, "episode": episode, "step": step, "task": "put a clean apple in fridge.",
            "task_type": "pick_clean_then_place_in_recep", "observation": observation, "plan": plan,
            "prev_plan": history[-1] if history else "", "history": list(history),
            "oracle": {"goal_text": "put a clean apple in fridge", **oracle, "action_type": plan.split()[0]},
        })
        history.append(plan)
    for row in rows:
        assert validate_row(row, need_oracle=True) == "", row
    return rows


def write_rows(path: Path, rows: list[dict[str, Any]]) -> Path:
    """Write rows as JSONL."""
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path


def real_expert_jsonl(out_dir: Path, n_trajectories: int = 2, seed: int = 0) -> Path | None:
    """D_exp built by the real expert dataset builder, or None while it is not available."""
    try:
        from deder_training.data.expert_dataset import build_expert_dataset
    except ImportError:
        return None
    result = Path(build_expert_dataset(out_dir, n_trajectories=n_trajectories, seed=seed))
    return result if result.is_file() else next(result.glob("*.jsonl"))
