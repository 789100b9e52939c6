"""Small synthetic D_Rtn rows (task, subgraph, 7 short rationales, plan) for smoke tests and benchmarks.

They have the shape and vocabulary of the oracle teacher's output on ALFRED-style episodes
(pick-and-place, clean, heat, cool) but come from templates, not from the simulator, so the policy
code can be exercised before the real D_Rtn exists. Real training uses the pipeline's D_Rtn.
"""

from __future__ import annotations

import random
from typing import Any

from deder_msgs_py.prompts import format_subgraph

OBJECTS = ("Apple", "Tomato", "Potato", "Egg", "Mug", "Cup", "Bread", "Lettuce")
SOURCES = ("CounterTop", "DiningTable", "SideTable", "Shelf")
TARGETS = ("Fridge", "Cabinet", "Drawer", "DiningTable", "CounterTop")
# task type -> (goal text template, the station where the object is transformed, its verb, adjective)
TEMPLATES = {
    "pick_and_place_simple": ("put a {o} in {t}", None, None, ""),
    "pick_clean_then_place_in_recep": ("put a clean {o} in {t}", "SinkBasin", "CleanObject", "clean"),
    "pick_heat_then_place_in_recep": ("put a hot {o} in {t}", "Microwave", "HeatObject", "heat"),
    "pick_cool_then_place_in_recep": ("put a cool {o} in {t}", "Fridge", "CoolObject", "cool"),
}


def _episode_plans(obj: str, source: str, target: str, station: str | None, verb: str | None) -> list[str]:
    plans = [f"GotoLocation {source}", f"PickupObject {obj} {source}"]
    if station is not None:
        plans += [f"GotoLocation {station}", f"{verb} {obj} {station}"]
    return plans + [f"GotoLocation {target}", f"PutObject {obj} {target}", "End"]


def _subgoal(plan: str) -> str:
    words = plan.split()
    phrases = {
        "GotoLocation": lambda: f"go to {words[1].lower()}",
        "PickupObject": lambda: f"pick up {words[1].lower()}",
        "PutObject": lambda: f"put {words[1].lower()} in {words[2].lower()}",
        "CleanObject": lambda: f"clean {words[1].lower()}",
        "HeatObject": lambda: f"heat {words[1].lower()}",
        "CoolObject": lambda: f"cool {words[1].lower()}",
        "End": lambda: "stop",
    }
    return phrases[words[0]]()


def synthetic_records(n_episodes: int = 12, seed: int = 0) -> list[dict[str, Any]]:
    """``n_episodes`` templated episodes as D_Rtn rows with ``task`` and ``subgraph`` filled in."""
    rng = random.Random(seed)
    rows: list[dict[str, Any]] = []
    for episode in range(n_episodes):
        task_type = rng.choice(sorted(TEMPLATES))
        goal_t, station, verb, _ = TEMPLATES[task_type]
        obj, source = rng.choice(OBJECTS), rng.choice(SOURCES)
        target = rng.choice([t for t in TARGETS if t not in (source, station)])
        goal = goal_t.format(o=obj.lower(), t=target.lower())
        plans = _episode_plans(obj, source, target, station, verb)
        distractors = rng.sample([o for o in OBJECTS if o != obj], 2)
        location, holding = "", ""
        for step, plan in enumerate(plans):
            triples = [("Agent", "At", location or "Room")]
            if holding:
                triples.append(("Agent", "Holds", obj))
            else:
                triples.append((obj, "On", source))
            triples += [(d, "On", rng.choice(SOURCES)) for d in distractors]
            triples += [(target, "Is", "Receptacle"), (source, "Is", "Receptacle")]
            state = f"agent holds {obj.lower()}" if holding else f"{obj.lower()} on {source.lower()}"
            state += f"; agent at {(location or 'room').lower()}"
            words = plan.split()
            rationales = [
                goal,
                state,
                ", ".join(plans[:step]) or "none",
                _subgoal(plan),
                ", ".join(_subgoal(p) for p in plans[step + 1 :]) or "nothing",
                " ".join(w.lower() for w in words[1:]) or "none",
                words[0],
            ]
            rows.append(
                {
                    "task_id": f"synthetic-{episode:03d}", "episode": episode, "step": step,
                    "task": goal, "task_type": task_type, "observation": f"You are at {location or 'room'}.",
                    "plan": plan, "prev_plan": plans[step - 1] if step else "", "history": plans[:step],
                    "rationales": rationales, "teacher": "synthetic", "retries": 0,
                    "subgraph": format_subgraph(triples),
                }
            )  # fmt: skip
            if words[0] == "GotoLocation":
                location = words[1]
            elif words[0] == "PickupObject":
                holding = obj
            elif words[0] == "PutObject":
                holding = ""
    return rows
