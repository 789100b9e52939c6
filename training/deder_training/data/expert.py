"""The PDDL-rule expert: ALFRED's sub-goal decomposition per task type, acting only on what it observed.

Each step it re-derives the next Table A.6 plan from its ``Belief`` (parsed observation text) and the
goal: take the target (searching likely receptacles when it has not seen one), change its state at the
Microwave/Fridge/SinkBasin, slice it with a knife, turn on the lamp, put it in the goal receptacle.
Search order (the receptacle-compatibility prior): receptacle types that accept the object in ALFRED's
``VAL_RECEPTACLE_OBJECTS`` first, open surfaces before closed containers (one step cheaper to check), the
goal receptacle last, then every other receptacle. Type-level ``GotoLocation`` is grounded by the
simulator's documented executor (``sim/plan_executor.py``); the expert predicts that grounding from its own
observations, never picks a search type whose grounding would revisit a receptacle it already looked into,
and falls back to ALFWorld's instance command (``go to sidetable 2``, counted) only where the rule cannot
reach the instance it needs.
"""

from __future__ import annotations

from dataclasses import dataclass

from deder_training.data.expert_belief import Belief, name_type
from deder_training.sim.scenes import SceneCatalog, default_catalog
from deder_training.sim.task import Goal

LAMP_SURFACES = ("desk", "sidetable", "dresser", "coffeetable", "diningtable", "tvstand", "shelf", "countertop")
KNIVES = ("knife", "butterknife")
_STATION = {"pick_clean_then_place_in_recep": ("sinkbasin", "CleanObject", "clean"),
            "pick_heat_then_place_in_recep": ("microwave", "HeatObject", "heat"),
            "pick_cool_then_place_in_recep": ("fridge", "CoolObject", "cool")}


@dataclass
class Intent:
    """Why the expert chose its plan: the sub-goal it serves and what it targets (for the oracle)."""

    plan: str
    subgoal: str
    remaining: list[str]
    target_object: str = ""
    target_receptacle: str = ""


def _num(name: str) -> int:
    return int(name.rsplit(" ", 1)[1])


class RuleExpert:
    """Chooses Table A.6 plans for one episode from observations and the PDDL goal."""

    def __init__(self, goal: Goal, catalog: SceneCatalog | None = None) -> None:
        self.goal = goal
        self.cat = catalog or default_catalog()
        self.belief = Belief()
        self.obj, self.parent = goal.object_target.lower(), goal.parent_target.lower()
        self.mrecep, self.toggle = goal.mrecep_target.lower(), goal.toggle_target.lower()
        self.placed: list[str] = []  # target instances put in the goal receptacle (or the mrecep)
        self.mrecep_done = ""  # the movable receptacle instance put in the goal receptacle
        self.knife_down = False
        self.last: Intent | None = None
        self._expected = ""  # where the last goto to a specific instance should land
        self._distrust = False  # set once the executor grounded such a goto elsewhere than predicted
        self.instance_gotos = 0
        self.mispredictions = 0
        self._bad_types: set[str] = set()  # display types the executor cannot ground (a name/type mismatch)
        self._failures = 0  # consecutive rejected plans

    # --- naming and sub-goals -----------------------------------------------------------------------
    def camel(self, display_type: str) -> str:
        """ALFRED CamelCase for a display type (``sinkbasin`` -> ``SinkBasin``)."""
        return self.cat.types.resolve(display_type) or display_type

    def _plan(self, action: str, *types: str) -> str:
        return " ".join([action, *(self.camel(t) for t in types)])

    def subgoals(self) -> list[str]:
        """ALFRED's sub-goal sequence for the goal, in words (the oracle's ``subgoal``/``remaining``)."""
        o, p, t = self.obj, self.parent, self.goal.task_type
        pre = ["pick up knife", f"slice {o}", "put down knife"] if self.goal.object_sliced else []
        if t == "pick_two_obj_and_place":
            return pre + [f"pick up {o}", f"put {o} in {p}", f"pick up another {o}", f"put {o} in {p}"]
        if t == "look_at_obj_in_light":
            return pre + [f"pick up {o}", f"turn on {self.toggle}"]
        if t in _STATION:
            return pre + [f"pick up {o}", f"{_STATION[t][2]} {o}", f"put {o} in {p}"]
        if t == "pick_and_place_with_movable_recep":
            return pre + [f"pick up {o}", f"put {o} in {self.mrecep}", f"pick up {self.mrecep}",
                          f"put {self.mrecep} in {p}"]
        return pre + [f"pick up {o}", f"put {o} in {p}"]

    def _intent(self, plan: str, idx: int, obj: str = "", recep: str = "") -> Intent:
        goals = self.subgoals()
        idx = min(idx, len(goals) - 1)
        obj, recep = self.camel(obj) if obj else "", self.camel(recep) if recep else ""
        words = plan.split()
        # A plan that names its object / receptacle is its own target (PutObject Apple Bowl: Apple, Bowl).
        if len(words) == 3 and words[0] != "go":
            obj, recep = words[1], words[2]
        elif len(words) == 2 and words[0] in ("ToggleObject", "SliceObject"):
            obj = words[1]
        elif len(words) == 2 and words[0] in ("GotoLocation", "OpenObject", "CloseObject"):
            recep = words[1]
        self.last = Intent(plan, goals[idx], goals[idx + 1:], obj, recep)
        return self.last

    # --- executor prediction and search -------------------------------------------------------------
    def _wanted(self) -> set[str]:
        wanted = {self.obj, self.toggle, self.mrecep} - {""}
        if self.goal.object_sliced:
            wanted |= set(KNIVES)
        if self.belief.holding:
            wanted.discard(name_type(self.belief.holding))
        return wanted

    def _in_place(self, recep: str) -> bool:
        return bool(self.parent) and name_type(recep) == self.parent

    def predict_goto(self, rtype: str) -> str:
        """The instance the executor's ``GotoLocation`` rules would choose, computed from the belief only."""
        b = self.belief
        instances = [r for r in b.receptacles if name_type(r) == rtype]
        held = name_type(b.holding) if b.holding else ""
        if held == self.obj and rtype == self.parent:  # rule 1: join a goal object already in place
            with_goal = [r for r in instances if any(name_type(o) == self.obj for o in b.contents.get(r, ()))]
            if with_goal:
                return min(with_goal, key=_num)
        wanted = self._wanted()  # rule 2: where a goal-relevant object was seen, not yet in place
        seen = [r for r in instances for o in b.contents.get(r, ()) if name_type(o) in wanted
                and not self._in_place(r) and r != b.location]
        if seen:
            return min(seen, key=_num)
        fresh = [r for r in instances if r not in b.visited and r != b.location]  # rule 3
        if fresh:
            return min(fresh, key=_num)
        rest = [r for r in instances if r != b.location]  # rule 4
        return min(rest, key=_num) if rest else (instances[0] if instances else "")

    def _search_types(self, target: str) -> list[str]:
        """Receptacle types to search for ``target``, most likely first."""
        types = list(dict.fromkeys(name_type(r) for r in self.belief.receptacles))
        if target in ("desklamp", "floorlamp"):
            likely = [t for t in LAMP_SURFACES if t in types]
        else:
            likely = [t for t in types if self.cat.can_contain(self.camel(t), self.camel(target))]
        # Each compatible type is equally likely a priori, so the cheapest to exhaust goes first:
        # one step per open surface, two per closed container.
        count = {t: sum(1 for r in self.belief.receptacles if name_type(r) == t) for t in likely}
        likely.sort(key=lambda t: (count[t] * (2 if self.cat.is_openable(self.camel(t)) else 1), types.index(t)))
        return likely + [t for t in types if t not in likely]

    def _search(self, target: str, idx: int) -> Intent:
        b, here = self.belief, self.belief.location
        if here and b.closed.get(here) and here not in b.visited:
            return self._intent(self._plan("OpenObject", name_type(here)), idx, target, name_type(here))
        for rtype in self._search_types(target):
            if rtype in self._bad_types:
                continue
            dest = self.predict_goto(rtype)
            if dest and dest not in b.visited and dest != here:
                return self._intent(self._plan("GotoLocation", rtype), idx, target, rtype)
        unseen = [r for r in b.receptacles if r not in b.visited and r != here]
        if unseen:  # the type-level rule cannot reach what is left (rule conflicts): go by instance
            return self._goto(min(unseen, key=lambda r: (name_type(r), _num(r))), idx, target)
        return self._intent("End", idx, target)  # searched everything: nothing left to try

    # --- primitives -----------------------------------------------------------------------------------
    def _goto(self, recep: str, idx: int, obj: str = "") -> Intent:
        """Go to one receptacle instance: the type-level plan when the executor grounds it there."""
        rtype = name_type(recep)
        self._expected = recep
        if self.predict_goto(rtype) == recep and not self._distrust and rtype not in self._bad_types:
            return self._intent(self._plan("GotoLocation", rtype), idx, obj, rtype)
        self.instance_gotos += 1
        return self._intent(f"go to {recep}", idx, obj, rtype)

    def _goto_or(self, recep: str, plan: str, idx: int, obj: str = "") -> Intent:
        """``plan`` when standing at ``recep`` (opening it first if closed), else go there."""
        b, rtype = self.belief, name_type(recep)
        if b.location != recep:
            return self._goto(recep, idx, obj)
        if b.closed.get(recep):
            return self._intent(self._plan("OpenObject", rtype), idx, obj, rtype)
        return self._intent(plan, idx, obj, rtype)

    def _take(self, otype: str, idx: int, exclude: tuple[str, ...] = (), prefer_sliced: bool = False) -> Intent:
        b = self.belief
        found = [(o, r) for o, r in b.seen_of_type(otype) if o not in exclude and o not in self.placed]
        if prefer_sliced:  # a sliced goal needs the instances the expert sliced
            found = [x for x in found if x[0] in b.sliced] or found
        if not found:
            return self._search(otype, idx)
        here = [x for x in found if x[1] == b.location]
        reachable = [x for x in found if self.predict_goto(name_type(x[1])) == x[1]]
        _, recep = (here or reachable or found)[0]
        return self._goto_or(recep, self._plan("PickupObject", otype, name_type(recep)), idx, otype)

    def _put_held(self, rtype: str, idx: int, instance: str = "") -> Intent:
        b, held = self.belief, name_type(self.belief.holding)
        if instance:
            target = instance
        elif b.location and name_type(b.location) == rtype:
            target = b.location
        else:
            target = self.predict_goto(rtype)
        if not target:
            return self._intent("End", idx, held, rtype)
        return self._goto_or(target, self._plan("PutObject", held, rtype), idx, held)

    # --- the decision ---------------------------------------------------------------------------------
    def act(self, observation: str) -> str:
        """Update the belief with ``observation`` and return the next plan."""
        prev = self.last.plan if self.last else ""
        was_held = self.belief.holding
        self.belief.update(observation)
        b = self.belief
        if prev.startswith(("GotoLocation", "go to")) and self._expected:
            if b.location != self._expected:
                self.mispredictions += 1
                self._distrust = True
            self._expected = ""
        self._failures = self._failures + 1 if b.last_failed else 0
        if b.last_failed and prev.startswith("GotoLocation"):
            self._bad_types.add(prev.split()[1].lower())
        if self._failures >= 3:  # the same belief keeps producing rejected plans: give up cleanly
            return self._intent("End", len(self.subgoals()) - 1).plan
        if prev.startswith("PutObject") and not b.last_failed and was_held:
            dest, kind = prev.split()[2].lower(), name_type(was_held)
            if kind == self.obj and dest in (self.parent, self.mrecep):
                self.placed.append(was_held)
            elif kind == self.mrecep and self.mrecep and dest == self.parent:
                self.mrecep_done = was_held
            elif kind in KNIVES:
                self.knife_down = True
        return self.decide().plan

    def decide(self) -> Intent:
        """The next plan with its sub-goal, from the belief alone."""
        b, g, t = self.belief, self.goal, self.goal.task_type
        held = name_type(b.holding) if b.holding else ""
        base = 3 if g.object_sliced else 0
        if g.object_sliced and not self.knife_down:
            return self._slice_phase(held)
        if t == "pick_and_place_with_movable_recep":
            return self._movable(held, base)
        if t == "pick_two_obj_and_place":
            n = len(self.placed)
            if n >= 2:
                return self._intent("End", base + 3)
            if held != self.obj:
                return self._take(self.obj, base + 2 * n, prefer_sliced=g.object_sliced)
            instance = b.where_is(self.placed[0]) if self.placed else ""
            return self._put_held(self.parent, base + 2 * n + 1, instance)
        if self.placed:
            return self._intent("End", len(self.subgoals()) - 1)
        if held != self.obj:
            return self._take(self.obj, base, prefer_sliced=g.object_sliced)
        if t == "look_at_obj_in_light":
            lamps = b.seen_of_type(self.toggle)
            if any(lamp in b.lamps_on for lamp, _ in lamps):
                return self._intent("End", base + 1)
            if not lamps:
                return self._search(self.toggle, base + 1)
            return self._goto_or(lamps[0][1], self._plan("ToggleObject", self.toggle), base + 1, self.toggle)
        if t in _STATION:
            station, action, verb = _STATION[t]
            done = {"clean": b.cleaned, "heat": b.heated, "cool": b.cooled}[verb]
            if b.holding not in done:
                if b.location and name_type(b.location) == station:
                    return self._intent(self._plan(action, self.obj, station), base + 1, self.obj, station)
                return self._intent(self._plan("GotoLocation", station), base + 1, self.obj, station)
            return self._put_held(self.parent, base + 2)
        return self._put_held(self.parent, base + 1)

    def _slice_phase(self, held: str) -> Intent:
        """Pick up a knife, slice the target where it lies, put the knife down."""
        b = self.belief
        need = 2 if self.goal.task_type == "pick_two_obj_and_place" else 1
        if sum(name_type(o) == self.obj for o in b.sliced) < need:
            if held not in KNIVES:
                knife = next((k for k in KNIVES if b.seen_of_type(k)), KNIVES[0])
                return self._take(knife, 0)
            found = [x for x in b.seen_of_type(self.obj) if x[0] not in b.sliced]
            if not found:
                return self._search(self.obj, 1)
            return self._goto_or(found[0][1], self._plan("SliceObject", self.obj), 1, self.obj)
        if held in KNIVES:
            here = name_type(b.location) if b.location else ""
            if here and self.cat.can_contain(self.camel(here), self.camel(held)) and not b.closed.get(b.location):
                return self._intent(self._plan("PutObject", held, here), 2, held, here)
            spots = [r for r in self._search_types(held) if self.cat.can_contain(self.camel(r), self.camel(held))]
            return self._put_held(spots[0], 2) if spots else self._intent("End", 2)
        self.knife_down = True  # not holding the knife any more (e.g. put down earlier)
        return self.decide()

    def _movable(self, held: str, base: int) -> Intent:
        """Object into the movable receptacle where that stands, then the receptacle into the goal one."""
        b = self.belief
        if self.mrecep_done:
            return self._intent("End", base + 3)
        if not self.placed:
            if held != self.obj:
                return self._take(self.obj, base, prefer_sliced=self.goal.object_sliced)
            boxes = b.seen_of_type(self.mrecep)
            if not boxes:
                return self._search(self.mrecep, base + 1)
            here = [x for x in boxes if x[1] == b.location]
            return self._goto_or((here or boxes)[0][1], self._plan("PutObject", self.obj, self.mrecep),
                                 base + 1, self.mrecep)
        if held != self.mrecep:
            box_at = b.where_is(self.placed[-1])  # the object is listed where its container stands
            boxes = [x for x in b.seen_of_type(self.mrecep) if x[1] == box_at] or b.seen_of_type(self.mrecep)
            if not boxes:
                return self._search(self.mrecep, base + 2)
            return self._goto_or(boxes[0][1], self._plan("PickupObject", self.mrecep, name_type(boxes[0][1])),
                                 base + 2, self.mrecep)
        return self._put_held(self.parent, base + 3)
