"""The rule-based executor: a Table A.6 type-level plan -> one ALFWorld instance command.

The paper's agent emits plans such as ``PickupObject Apple CounterTop``; a "rule-based policy that
directly interacts with the environment" grounds them. Rules (deterministic; "lowest-numbered" means the
smallest display number, ``drawer 1`` before ``drawer 2``):

* ``GotoLocation R`` — (1) holding a goal object and ``R`` is the goal receptacle type: an instance that
  already holds a goal object (pick_two needs both in one), (2) an instance other than the one the agent
  stands at where it last saw a goal-relevant object (target, lamp, movable receptacle, knife for sliced
  goals) not yet in place (the goal's object also counts as out of place until it shows the state and
  slicing the goal asks for), (3) the lowest-numbered instance the agent has not looked into yet, (4) else
  the lowest-numbered one that is not where the agent stands. ``R`` may be an object type, as in ALFRED's
  own plans (``GotoLocation DeskLamp``): the receptacle where the agent last saw one, else where one is.
* Receptacle arguments of other plans (``OpenObject R``, ``PickupObject O R``, ``PutObject O R``,
  ``HeatObject O R`` ...) — the receptacle the agent went to if it has type ``R``, else the
  lowest-numbered one of type ``R`` at the agent's location.
* Object arguments — held plans (Put/Heat/Cool/Clean) use the held object, which must have type ``O``;
  Pickup/Toggle/Slice take the lowest-numbered visible instance, preferring one not already in place
  for the goal (Pickup) or not yet sliced (Slice).

Two executors apply these rules with different knowledge (deder_msgs_py.serving.EXECUTORS):

* ``agent`` (the default everywhere: what a robot's skill layer can do) — only what the agent observed
  and what it was told: where it last saw each object (``World.last_seen``), what it looked into, what it
  holds, what is visible where it stands, the states it gave objects itself (heated, cooled, cleaned,
  sliced), and the goal the agent itself holds (``hold``: the policy's goal after reading the instruction,
  kg_node's ``KnowledgeGraph.task``; by default the task description the agent was given, read as a goal
  template; a text that is no template leaves the goal-dependent preferences out). ``GotoLocation`` to an
  object type goes only where one was seen.
* ``oracle`` (``--executor oracle``, for comparison with earlier figures): the environment's true goal and
  placement, and ``GotoLocation <object type>`` goes "else where one is", seen or not.
"""

from __future__ import annotations

from deder_training.sim.scenes import SceneCatalog
from deder_training.sim.task import Goal
from deder_training.sim.world import World

PLAN_ARITY: dict[str, tuple[int, int]] = {  # action -> (min, max) type arguments
    "GotoLocation": (1, 1), "OpenObject": (1, 1), "CloseObject": (1, 1), "PickupObject": (1, 2),
    "PutObject": (2, 2), "ToggleObject": (1, 1), "SliceObject": (1, 1), "HeatObject": (1, 2),
    "CoolObject": (1, 2), "CleanObject": (1, 2), "End": (0, 0), "NoOp": (0, 0),
}
_ACTIONS = {a.lower(): a for a in PLAN_ARITY}
_DEFAULT_TOOL = {"HeatObject": "Microwave", "CoolObject": "Fridge", "CleanObject": "SinkBasin"}
_GOAL_STATE = {"pick_clean_then_place_in_recep": "clean", "pick_heat_then_place_in_recep": "hot",
               "pick_cool_then_place_in_recep": "cool"}  # the Entity flag a goal's object must show

class PlanError(ValueError):
    """A plan string that cannot be grounded; the message says why."""


def plan_action(plan: str) -> str | None:
    """The canonical Table A.6 action of ``plan`` (case-insensitive first word), or None."""
    words = plan.split()
    return _ACTIONS.get(words[0].lower()) if words else None


def _number(world: World, entity_id: str) -> int:
    tail = world.entities[entity_id].name.rpartition(" ")[2]
    return int(tail) if tail.isdigit() else 0


def _lowest(world: World, ids) -> str | None:
    return min(ids, key=lambda e: _number(world, e), default=None)


class PlanExecutor:
    """Grounds type-level plans on a world with the rules of the module docstring; what it may know of the
    goal and of the room is its subclass's (``AgentExecutor``, ``OracleExecutor``)."""

    kind = ""

    def __init__(self, world: World, goal: Goal | None, catalog: SceneCatalog) -> None:
        self.world, self.goal, self.catalog = world, goal, catalog

    # --- what the executor knows (the subclasses') -------------------------------------------------
    def known_places(self) -> dict[str, str]:
        """object id -> the receptacle id it is known to be in/on."""
        raise NotImplementedError

    def shows_state(self, obj_id: str, state: str) -> bool:
        """Whether the object is known to be ``state`` (an Entity flag: hot, cool, clean, sliced)."""
        raise NotImplementedError

    def unseen_places(self, otype: str) -> list[str]:
        """Receptacles where an ``otype`` is although it was never seen there ([]: not known)."""
        return []

    def holders(self, otype: str, instances: list[str]) -> list[str]:
        """Those of ``instances`` known to hold an ``otype``."""
        ents = self.world.entities
        return [r for r in instances if any(ents[o].type == otype and p == r for o, p in self.known_places().items())]

    def missing(self, otype: str) -> PlanError:
        """The error for ``GotoLocation otype`` with nowhere known to go (the room's receptacles are in the
        room description the agent reads first; objects only in what it has seen)."""
        if otype in self.catalog.receptacle_types and otype not in self.catalog.movable_receptacles:
            return PlanError(f"no {otype} in this room")
        return PlanError(f"no {otype} seen yet; GotoLocation a receptacle to look for one")

    def executed(self, command: str) -> None:
        """The environment ran ``command`` (an instance command that succeeded)."""

    def _type(self, name: str) -> str:
        resolved = self.catalog.types.resolve(name)
        if resolved is None:
            raise PlanError(f"unknown type {name!r}; use an ALFRED type such as Apple or CounterTop")
        return resolved

    def ground(self, plan: str) -> str:
        """The instance command for ``plan``; raises PlanError with a reason."""
        words = plan.split()
        action = plan_action(plan)
        if action is None:
            raise PlanError(f"unknown plan action {words[0] if words else ''!r}; expected one of {sorted(PLAN_ARITY)}")
        lo, hi = PLAN_ARITY[action]
        args = [self._type(w) for w in words[1:]]
        if not lo <= len(args) <= hi:
            raise PlanError(f"{action} takes {lo if lo == hi else f'{lo} to {hi}'} argument(s), got {len(args)}: {plan!r}")
        return getattr(self, f"_ground_{action}")(*args)

    # --- receptacles -------------------------------------------------------------------------------
    def _receptacle_here(self, rtype: str) -> str:
        w = self.world
        if w.at_receptacle is not None and w.entities[w.at_receptacle].type == rtype:
            if w.entities[w.at_receptacle].location == w.agent_location:
                return w.at_receptacle
        found = _lowest(w, [r for r in w.visible_receptacles() if w.entities[r].type == rtype])
        if found is None:
            raise PlanError(f"no {rtype} at the agent's location; GotoLocation {rtype} first")
        return found

    def _wanted_types(self) -> set[str]:
        g = self.goal
        if g is None:
            return set()
        wanted = {g.object_target, g.toggle_target, g.mrecep_target} - {""}
        if g.object_sliced:
            wanted |= set(self.catalog.domain_rules["SliceObject"])
        if self.world.holding is not None:
            wanted.discard(self.world.entities[self.world.holding].type)
        return wanted

    def _in_place(self, obj_id: str) -> bool:
        """Known to be in or on a goal receptacle, and for the goal's object in the state and slicing the
        goal asks for (a dirty butter knife on the counter of ``put a clean butterknife in countertop`` is
        still to fetch); False without a goal."""
        ents, g = self.world.entities, self.goal
        place = self.known_places().get(obj_id)
        if g is None or place is None or ents[place].type != g.parent_target:
            return False
        if ents[obj_id].type != g.object_target:
            return True
        state = _GOAL_STATE.get(g.task_type)
        return (state is None or self.shows_state(obj_id, state)) and (not g.object_sliced
                                                                      or self.shows_state(obj_id, "sliced"))

    def _ground_GotoLocation(self, rtype: str) -> str:  # noqa: N802 - named after the plan action
        w, ents, g = self.world, self.world.entities, self.goal
        instances = [r for r in w.by_type.get(rtype, ()) if ents[r].is_receptacle]
        if not instances:
            return self._goto_object(rtype)
        places = self.known_places()
        target = None
        held = ents[w.holding] if w.holding is not None else None
        if g is not None and held is not None and held.type == g.object_target and rtype == g.parent_target:
            target = _lowest(w, self.holders(g.object_target, instances))
        if target is None:
            wanted = self._wanted_types()
            # Not where the agent stands: "GotoLocation R" at an R means another R (else searches stall).
            target = _lowest(w, {r for o, r in places.items() if r in instances and ents[o].type in wanted
                                 and not self._in_place(o) and r != w.at_receptacle})
        if target is None:
            target = _lowest(w, [r for r in instances if r not in w.visited and r != w.at_receptacle])
        if target is None:
            target = _lowest(w, [r for r in instances if r != w.at_receptacle]) or instances[0]
        return f"go to {ents[target].name}"

    def _goto_object(self, otype: str) -> str:
        """ALFRED's ``GotoLocation desklamp``: to where an instance was last seen (another receptacle than
        the one the agent stands at when there is one); the oracle also goes where one is, unseen."""
        w, ents = self.world, self.world.entities
        seen = [r for o, r in self.known_places().items() if ents[o].type == otype]
        target = _lowest(w, [r for r in seen if r != w.at_receptacle] or seen or self.unseen_places(otype))
        if target is None:
            raise self.missing(otype)
        return f"go to {ents[target].name}"

    def _ground_OpenObject(self, rtype: str) -> str:  # noqa: N802
        return f"open {self.world.entities[self._receptacle_here(rtype)].name}"

    def _ground_CloseObject(self, rtype: str) -> str:  # noqa: N802
        return f"close {self.world.entities[self._receptacle_here(rtype)].name}"

    # --- objects -----------------------------------------------------------------------------------
    def _held(self, otype: str) -> str:
        w = self.world
        if w.holding is None:
            raise PlanError(f"not holding anything; PickupObject {otype} first")
        held = w.entities[w.holding]
        if held.type != otype:
            raise PlanError(f"holding a {held.type}, not a {otype}")
        return held.name

    def _visible_pairs(self, otype: str) -> list[tuple[str, str]]:
        """(object, receptacle) for each visible instance of ``otype`` at the agent's location."""
        w = self.world
        return [(o, r) for r in w.visible_receptacles() if w.is_accessible(r) for o in w.contents[r]
                if w.entities[o].type == otype]

    def _visible_here(self, otype: str) -> list[str]:
        return list(dict.fromkeys(o for o, _ in self._visible_pairs(otype)))

    def _ground_PickupObject(self, otype: str, rtype: str | None = None) -> str:  # noqa: N802
        w, ents = self.world, self.world.entities
        if rtype is None:
            pairs = self._visible_pairs(otype)
        else:
            r = self._receptacle_here(rtype)
            if not w.is_accessible(r):
                raise PlanError(f"{ents[r].name} is closed; OpenObject {rtype} first")
            pairs = [(o, r) for o in w.contents[r] if ents[o].type == otype]
        if not pairs:
            raise PlanError(f"no {otype} visible {'here' if rtype is None else f'in/on the {rtype}'}")
        fresh = [p for p in pairs if not self._in_place(p[0])] or pairs
        o, r = min(fresh, key=lambda p: _number(w, p[0]))
        return f"take {ents[o].name} from {ents[r].name}"

    def _ground_PutObject(self, otype: str, rtype: str) -> str:  # noqa: N802
        held = self._held(otype)
        w = self.world
        if rtype in self.catalog.movable_receptacles and rtype not in {
                w.entities[r].type for r in w.visible_receptacles()}:
            movable = _lowest(w, self._visible_here(rtype))
            if movable is None:
                raise PlanError(f"no {rtype} visible here")
            return f"put {held} in/on {w.entities[movable].name}"
        return f"put {held} in/on {w.entities[self._receptacle_here(rtype)].name}"

    def _ground_ToggleObject(self, otype: str) -> str:  # noqa: N802
        w = self.world
        lamps = [o for r in w.visible_receptacles() for o in w.contents[r] if w.entities[o].type == otype
                 and w.entities[o].toggleable]
        if not lamps:
            raise PlanError(f"no {otype} at the agent's location")
        return f"use {w.entities[_lowest(w, lamps)].name}"

    def _ground_SliceObject(self, otype: str) -> str:  # noqa: N802
        w = self.world
        if w.holding is None or w.entities[w.holding].type not in self.catalog.domain_rules["SliceObject"]:
            raise PlanError("SliceObject needs a Knife or ButterKnife in hand")
        candidates = self._visible_here(otype)
        if not candidates:
            raise PlanError(f"no {otype} visible here")
        o = _lowest(w, [c for c in candidates if not w.entities[c].sliced] or candidates)
        return f"slice {w.entities[o].name} with {w.entities[w.holding].name}"

    def _state_change(self, verb: str, action: str, otype: str, rtype: str | None) -> str:
        held = self._held(otype)
        r = self._receptacle_here(rtype or _DEFAULT_TOOL[action])
        return f"{verb} {held} with {self.world.entities[r].name}"

    def _ground_HeatObject(self, otype: str, rtype: str | None = None) -> str:  # noqa: N802
        return self._state_change("heat", "HeatObject", otype, rtype)

    def _ground_CoolObject(self, otype: str, rtype: str | None = None) -> str:  # noqa: N802
        return self._state_change("cool", "CoolObject", otype, rtype)

    def _ground_CleanObject(self, otype: str, rtype: str | None = None) -> str:  # noqa: N802
        return self._state_change("clean", "CleanObject", otype, rtype)


class OracleExecutor(PlanExecutor):
    """The environment's executor: the true goal and the true placement of everything, seen or not."""

    kind = "oracle"

    def __init__(self, world: World, goal: Goal, catalog: SceneCatalog) -> None:
        super().__init__(world, goal, catalog)

    def known_places(self) -> dict[str, str]:
        ents = self.world.entities
        return {o: r for o, r in self.world.last_seen.items() if r in ents[o].parents}

    def shows_state(self, obj_id: str, state: str) -> bool:
        return bool(getattr(self.world.entities[obj_id], state))

    def unseen_places(self, otype: str) -> list[str]:
        ents = self.world.entities
        return [p for o in self.world.by_type.get(otype, ()) for p in ents[o].parents]

    def holders(self, otype: str, instances: list[str]) -> list[str]:
        ents = self.world.entities
        return [r for r in instances if any(ents[o].type == otype for o in self.world.contents[r])]

    def missing(self, otype: str) -> PlanError:
        if otype not in self.world.by_type:
            return PlanError(f"no {otype} in this room")
        return PlanError(f"no {otype} in/on any receptacle of this room")

    def _in_place(self, obj_id: str) -> bool:
        """In or on a goal receptacle now (its true placement), in the goal's state and slicing."""
        ents, g = self.world.entities, self.goal
        if not any(ents[p].type == g.parent_target for p in ents[obj_id].parents):
            return False
        if ents[obj_id].type != g.object_target:
            return True
        state = _GOAL_STATE.get(g.task_type)
        return (state is None or self.shows_state(obj_id, state)) and (not g.object_sliced or ents[obj_id].sliced)
