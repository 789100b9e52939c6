"""The nine hand-written seed examples of query-rationale pairs (paper App. B): one per ALFRED task type
plus a search step and a finishing step, phrased like the oracle so every teacher sees one style."""

from __future__ import annotations

import hashlib
import json
from typing import Any

from deder_msgs_py.prompts import M_RATIONALES


def _example(name: str, task_type: str, task: str, observation: str, history: list[str], plan: str,
             rationales: list[str]) -> dict[str, Any]:
    if len(rationales) != M_RATIONALES:
        raise ValueError(f"seed example {name} has {len(rationales)} rationales, expected {M_RATIONALES}")
    return {"task_id": f"seed/{name}", "episode": -1, "step": len(history), "task": task,
            "task_type": task_type, "observation": observation, "plan": plan,
            "prev_plan": history[-1] if history else "", "history": history, "rationales": rationales}


SEED_EXAMPLES: tuple[dict[str, Any], ...] = (
    _example("pick_and_place_simple", "pick_and_place_simple", "put a mug in the coffeemachine.",
             "You arrive at loc 3. On the countertop 1, you see a mug 1, a knife 2, and a bread 1.",
             ["GotoLocation CounterTop"], "PickupObject Mug CounterTop",
             ["put a mug in coffeemachine", "mug on countertop; agent at countertop; holding nothing",
              "GotoLocation CounterTop", "pick up mug", "go to coffeemachine, put mug in coffeemachine",
              "mug countertop", "PickupObject"]),
    _example("pick_two_obj_and_place", "pick_two_obj_and_place", "put two cds in the safe.",
             "You put the cd 1 in/on the safe 1.",
             ["GotoLocation Desk", "PickupObject CD Desk", "GotoLocation Safe", "PutObject CD Safe"],
             "GotoLocation Shelf",
             ["put two cd in safe", "cd in safe; cd on shelf; agent at safe; holding nothing",
              "PickupObject CD Desk, GotoLocation Safe, PutObject CD Safe", "go to shelf",
              "pick up cd, go to safe, put cd in safe", "cd shelf", "GotoLocation"]),
    _example("look_at_obj_in_light", "look_at_obj_in_light", "look at alarmclock under the desklamp.",
             "You pick up the alarmclock 2 from the desk 1.",
             ["GotoLocation Desk", "PickupObject AlarmClock Desk"], "ToggleObject DeskLamp",
             ["look at alarmclock under desklamp", "desklamp on desk; agent at desk; holding alarmclock",
              "GotoLocation Desk, PickupObject AlarmClock Desk", "turn on desklamp", "none",
              "desklamp", "ToggleObject"]),
    _example("pick_clean_then_place_in_recep", "pick_clean_then_place_in_recep",
             "put a clean apple in fridge.", "You arrive at loc 9. On the sinkbasin 1, you see nothing.",
             ["GotoLocation CounterTop", "PickupObject Apple CounterTop", "GotoLocation SinkBasin"],
             "CleanObject Apple SinkBasin",
             ["put a clean apple in fridge", "agent at sinkbasin; holding apple",
              "GotoLocation CounterTop, PickupObject Apple CounterTop, GotoLocation SinkBasin",
              "clean apple", "go to fridge, put apple in fridge", "apple sinkbasin", "CleanObject"]),
    _example("pick_heat_then_place_in_recep", "pick_heat_then_place_in_recep",
             "heat some egg and put it in garbagecan.",
             "You arrive at loc 12. The microwave 1 is closed.",
             ["GotoLocation Fridge", "OpenObject Fridge", "PickupObject Egg Fridge", "GotoLocation Microwave"],
             "HeatObject Egg Microwave",
             ["put a hot egg in garbagecan", "agent at microwave; holding egg",
              "OpenObject Fridge, PickupObject Egg Fridge, GotoLocation Microwave", "heat egg",
              "go to garbagecan, put egg in garbagecan", "egg microwave", "HeatObject"]),
    _example("pick_cool_then_place_in_recep", "pick_cool_then_place_in_recep",
             "put a cool tomato in countertop.", "You arrive at loc 5. The fridge 1 is closed.",
             ["GotoLocation SinkBasin", "PickupObject Tomato SinkBasin", "GotoLocation Fridge"],
             "CoolObject Tomato Fridge",
             ["put a cool tomato on countertop", "agent at fridge; holding tomato",
              "GotoLocation SinkBasin, PickupObject Tomato SinkBasin, GotoLocation Fridge", "cool tomato",
              "go to countertop, put tomato on countertop", "tomato fridge", "CoolObject"]),
    _example("pick_and_place_with_movable_recep", "pick_and_place_with_movable_recep",
             "put a bowl with a pencil in it on the desk.",
             "You pick up the pencil 1 from the sidetable 1.",
             ["GotoLocation SideTable", "PickupObject Pencil SideTable", "GotoLocation Shelf"],
             "PutObject Pencil Bowl",
             ["put a pencil in a bowl on desk", "bowl on shelf; agent at shelf; holding pencil",
              "GotoLocation SideTable, PickupObject Pencil SideTable, GotoLocation Shelf", "put pencil in bowl",
              "pick up bowl, go to desk, put bowl on desk", "pencil bowl", "PutObject"]),
    _example("search_closed_receptacle", "pick_and_place_simple", "put some soapbar on toilet.",
             "You arrive at loc 7. The cabinet 1 is closed.", ["GotoLocation Cabinet"], "OpenObject Cabinet",
             ["put a soapbar on toilet", "agent at cabinet; holding nothing", "GotoLocation Cabinet",
              "find soapbar", "pick up soapbar, go to toilet, put soapbar on toilet", "cabinet", "OpenObject"]),
    _example("finish", "pick_and_place_simple", "put a pen in the drawer.",
             "You put the pen 1 in/on the drawer 1.",
             ["GotoLocation Desk", "PickupObject Pen Desk", "GotoLocation Drawer", "PutObject Pen Drawer"],
             "End",
             ["put a pen in drawer", "pen in drawer; agent at drawer; holding nothing",
              "PickupObject Pen Desk, GotoLocation Drawer, PutObject Pen Drawer", "task complete", "none",
              "none", "End"]),
)


def seed_examples_sha256() -> str:
    """Hash of the seed examples, recorded in every D_Rtn manifest."""
    return hashlib.sha256(json.dumps(SEED_EXAMPLES, sort_keys=True).encode()).hexdigest()
