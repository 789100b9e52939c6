"""The ``agent`` executor (sim/plan_executor.py's rules, with a robot's knowledge): it grounds a type-level
plan from what the agent observed (``World.last_seen``, what it holds, what is visible where it stands), the
states it gave objects itself, and the goal the agent holds (``hold``: the policy's goal after reading the
instruction, kg_node's ``KnowledgeGraph.task``), never from the environment's goal or anything unobserved."""

from __future__ import annotations

from deder_task.goal_templates import goal_match

from deder_training.sim.plan_executor import PlanExecutor
from deder_training.sim.scenes import SceneCatalog
from deder_training.sim.task import Goal
from deder_training.sim.world import World

_STATE_VERBS = {"heat": "hot", "cool": "cool", "clean": "clean", "slice": "sliced"}  # command verb -> flag
_KIND_TYPES = {"two": "pick_two_obj_and_place", "look": "look_at_obj_in_light", "movable":
               "pick_and_place_with_movable_recep", "simple": "pick_and_place_simple"}
_STATE_TYPES = {"clean": "pick_clean_then_place_in_recep", "heat": "pick_heat_then_place_in_recep",
                "hot": "pick_heat_then_place_in_recep", "cool": "pick_cool_then_place_in_recep"}



def goal_from_text(text: str, catalog: SceneCatalog) -> Goal | None:
    """The goal a goal-template text states (``put a hot egg in countertop`` -> heat, Egg, CounterTop), or
    None for a text that matches no template or names a type the catalog does not know."""
    matched = goal_match(text) if isinstance(text, str) else None
    if matched is None:
        return None
    kind, slots = matched
    task_type = _STATE_TYPES[slots["s"]] if kind == "state" else _KIND_TYPES[kind]
    names = {"object_target": slots.get("o"), "parent_target": slots.get("r"), "mrecep_target": slots.get("m"),
             "toggle_target": slots.get("l")}
    resolved = {key: catalog.types.resolve(word) for key, word in names.items() if word}
    if None in resolved.values():
        return None
    return Goal(task_type, object_sliced=bool(slots.get("sl")), **resolved)


class AgentExecutor(PlanExecutor):
    """A robot's skill layer: grounds from what the agent observed and the goal the agent holds, never from
    the environment's goal or anything unobserved."""

    kind = "agent"

    def __init__(self, world: World, catalog: SceneCatalog, goal: Goal | str | None = None) -> None:
        super().__init__(world, None, catalog)
        self._states: dict[str, set[str]] = {flag: set() for flag in _STATE_VERBS.values()}
        self.hold(goal)

    def hold(self, goal: Goal | str | None) -> None:
        """The goal the agent holds now: a Goal, a goal-template text, or None / other text (no goal)."""
        self.goal = goal if isinstance(goal, Goal) or goal is None else goal_from_text(goal, self.catalog)

    def known_places(self) -> dict[str, str]:
        w, ents = self.world, self.world.entities
        return {o: r for o, r in w.last_seen.items()
                if o != w.holding and (w.holding is None or ents[o].container != w.holding)}

    def shows_state(self, obj_id: str, state: str) -> bool:
        return obj_id in self._states.get(state, ())

    def executed(self, command: str) -> None:
        words = command.split()
        flag = _STATE_VERBS.get(words[0]) if words else None
        if flag is not None and len(words) >= 3:
            obj = self.world.by_name.get(" ".join(words[1:3]))
            if obj is not None:
                self._states[flag].add(obj)
