"""The plans on objects only as the goal calls for them, and the afforded plans that fit the goal
(``goal_afford``: these and ``end_checks.afford_end``). Plain logic, no rclpy.

A templated goal names what the agent picks up (``goal_templates.goal_objects``: the object, the movable
receptacle, a slicer for a sliced goal) and where each goes (``goal_templates.goal_places``);
``afford_goal_objects`` drops every other ``PickupObject`` and the pickup of what already lies where it
goes, every ``PutObject`` of those elsewhere (and the object's before its state and slicing show), and any
heat, cool, clean, slice or toggle the goal does not ask for, and where the KG pins the expert's next plan
down (``_next_steps``: the put of what is carried ready at its place, a sliced goal's knife, cut and knife
put, the pickup of the goal's object lying here, the heat at the station) keeps only that; ``goal_afford``
applies the End checks and these, on the task itself when it is a goal template and on Φ_R's goal
rationale otherwise (grounded on the instruction's words, ``goal_grounding.ground_goal``).
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Sequence

from deder_msgs_py.plans import SLICER_PLACES, SLICERS
from deder_msgs_py.rule_registry import GOAL_RULES

from deder_task.end_checks import afford_end
from deder_task.goal_grounding import ground_goal
from deder_task.goal_templates import GOAL, STATES, goal_match, slot_objects, slot_places

_STATE_VERBS = {"HeatObject": "hot", "CoolObject": "cool", "CleanObject": "clean"}
_SLICERS = frozenset(k.lower() for k in SLICERS)
_SLICER_PLACES = {k.lower(): frozenset(r.lower() for r in rs) for k, rs in SLICER_PLACES.items()}


def afford_goal_objects(afford: Collection[str] | None, rationales: Sequence[str],
                        achieved: Collection[str] | None = None, pinned: bool = True) -> list[str] | None:
    """``afford`` without the plans on objects that the templated goal rationale of ``rationales`` does not call
    for: ``PickupObject X R`` of an X it does not name (``goal_templates.goal_objects``), or of an X already where
    the goal puts it (the mug of a movable goal off its shelf, the pencil out of the mug) unless the goal still asks
    for a state or a slicing the KG does not show (not for two objects); ``PutObject X R`` of an X it names
    somewhere else than where it goes (``goal_templates.goal_places``; what it does not name may be put down
    anywhere), and, with ``achieved``, the goal object's put before the KG shows the state or the slicing the goal
    asks for; for a movable goal, the receptacle's pickup or put before the KG shows the object in it (carried
    empty, it could only go to the target, where the object cannot follow it with the agent's one hand full), once
    it does the pickup of another object, and, while the agent's hands are empty at such a receptacle, anything but
    its pickup; while the agent holds what is ready to go where it goes and stands at that place, anything but
    putting it there, or opening the place first when the KG affords only that (shut); a heat, cool or clean other
    than the goal's on its object; ``SliceObject`` of anything but a sliced goal's object, and once the KG shows it
    cut; before that, the object's pickup and the knife's put; ``ToggleObject`` of anything but a ``look at`` goal's
    lamp. With ``achieved`` and ``pinned``, where the KG pins the expert's next plan down, only that plan
    (``_next_steps``; the rule ``pinned_steps``).
    Unchanged for a goal that matches no template, a partial rationale set or no restriction (None)."""
    if afford is None or len(rationales) <= GOAL:
        return None if afford is None else list(afford)
    matched = goal_match(rationales[GOAL])
    if matched is None:
        return list(afford)
    kind, g = matched
    wanted, places = slot_objects(g), slot_places(kind, g)
    o, state = g["o"], STATES.get(g.get("s") or "")
    ready = {f"{o} is {state}"} if state else set()
    if g.get("sl"):
        ready.add(f"{o} is sliced")

    def settled(x: str) -> bool:
        """Whether an X lying where the goal puts it is done with: the movable receptacle always, the object
        once the KG shows the state and slicing the goal asks for (with none asked, at once). Not for two
        objects: the pair must share one receptacle, and the type-level plan cannot tell the countertop the
        first went to from another countertop whose X has to join it (the expert does that)."""
        if kind == "two":
            return False
        return x != o or not ready or (achieved is not None and ready <= set(achieved))

    done = set(achieved) if achieved is not None else None
    packed = kind == "movable" and done is not None and f"put {o} in {g['m']}" in done
    # a sliced goal before the KG shows the cut: the knife stays in hand, the whole object where it lies
    cut = done is not None and f"{o} is sliced" in done
    slicing = bool(g.get("sl")) and done is not None and not cut

    def fits(plan: str) -> bool:
        verb, *args = plan.split()
        x = args[0].lower() if args else ""
        if kind == "movable" and done is not None and verb in ("PickupObject", "PutObject") and (
                (x == g["m"] and not packed) or (x == o and verb == "PickupObject" and packed)):
            return False  # the receptacle is carried only with the object in it; then no second object
        if slicing and (verb == "PickupObject" and x == o or verb == "PutObject" and x in _SLICERS):
            return False  # a sliced goal: the knife stays in hand and the whole object where it lies until the cut
        if verb == "PickupObject":
            return x in wanted and not (len(args) == 2 and args[1].lower() in places.get(x, ()) and settled(x))
        if verb == "PutObject" and len(args) == 2 and x in places:
            if x == o and achieved is not None and not ready <= set(achieved):
                return False
            return args[1].lower() in places[x]
        if verb in _STATE_VERBS:
            return x == o and _STATE_VERBS[verb] == state
        if verb == "SliceObject":
            return x == o and bool(g.get("sl")) and not (kind != "two" and cut)
        if verb == "ToggleObject":
            return kind == "look" and x == g["l"]
        return True

    kept = [plan for plan in afford if fits(plan)]
    if done is None or not pinned:
        return kept
    split = [(plan, plan.split()) for plan in kept]
    for step in _next_steps(kind, g, places, done, packed, ready, cut):
        only = [plan for plan, a in split if step(a)]
        if only:
            return only
    return kept


def _next_steps(kind: str, g: dict[str, str], places: dict[str, frozenset[str]], done: set[str], packed: bool,
                ready: set[str], cut: bool) -> list[Callable[[list[str]], bool]]:
    """Where the KG pins the expert's next plan down (``RuleExpert.decide``'s order), tests of a split plan;
    ``afford_goal_objects`` keeps only the plans of the first test that some afforded plan passes:

    1. holding what is ready to go where it goes (the object in its state and slicing, the movable
       receptacle packed), at that place: put it there, or open the place first (shut);
    2. hands empty beside the packed movable receptacle: take it up (not off to an empty one elsewhere);
    3. a sliced goal's knife in hand: before the cut, cut the object lying here; after it, beside the
       object, put the knife down here where a knife may go (``SLICER_PLACES``; not into the fridge);
    4. hands empty: a sliced goal's knife before the cut, else the goal's object lying here (not one
       where it goes: the first of two, the object on its target);
    5. holding the object short of its state, at the station: heat, cool or clean it.

    Two sliced objects: the type-level KG shows one cut as both, so after the first nothing is pinned but
    the pickup of the object."""
    o, m = g["o"], g.get("m")
    held = {f[len("holding "):] for f in done if f.startswith("holding ")}
    sliced_goal = bool(g.get("sl"))
    steps: list[Callable[[list[str]], bool]] = []
    carried = next((x for x in places if x in held and places[x] and (x != o or ready <= done)
                    and (x != m or packed)), None)
    if carried is not None:
        steps += [lambda a: a[0] == "PutObject" and a[1].lower() == carried and a[-1].lower() in places[carried],
                  lambda a: a[0] == "OpenObject" and a[-1].lower() in places[carried]]
    if packed and not held and f"near {m}" in done:
        steps.append(lambda a: a[0] == "PickupObject" and a[1].lower() == m)
    if sliced_goal and held & _SLICERS and not cut:
        steps.append(lambda a: a[0] == "SliceObject" and a[1].lower() == o)
    elif sliced_goal and held & _SLICERS and kind != "two" and f"near {o}" in done:
        at = {f[len("at "):] for f in done if f.startswith("at ")}
        steps.append(lambda a: a[0] == "PutObject" and a[1].lower() in _SLICERS and len(a) == 3
                     and a[2].lower() in at and a[2].lower() in _SLICER_PLACES.get(a[1].lower(), ()))
    if not held and sliced_goal and not cut:
        steps.append(lambda a: a[0] == "PickupObject" and a[1].lower() in _SLICERS)
    elif not held and not packed and (cut or not sliced_goal):
        steps.append(lambda a: a[0] == "PickupObject" and len(a) == 3 and a[1].lower() == o
                     and a[2].lower() not in places.get(o, ()))
    if o in held and not ready <= done:
        steps.append(lambda a: a[0] in _STATE_VERBS and a[1].lower() == o)
    return steps


def goal_afford(afford: Collection[str] | None, rationales: Sequence[str],
                achieved: Collection[str] | None, task: str | None = None,
                rules: Collection[str] = GOAL_RULES) -> list[str] | None:
    """The afforded plans that fit the goal: no ``End`` before the KG shows it done (``afford_end``, the rule
    ``end_check``), and no pickup or put it does not use (``afford_goal_objects``, ``goal_filter``, with
    ``pinned_steps``). What the planner decodes over; ``rules``: which of rule_registry.GOAL_RULES are on.

    The goal is Φ_R's goal rationale, or ``task`` itself when the task is one of the goal templates (an
    ALFWorld templated goal says exactly what is to be done; a human instruction does not, and Φ_R's
    rationale stands in for it, made to agree with what the instruction's words say (``ground_goal``, the
    rule ``goal_words``)."""
    if task is not None and len(rationales) > GOAL:
        if goal_match(task) is not None:
            rationales = [*rationales]
            rationales[GOAL] = task
        elif "goal_words" in rules and (grounded := ground_goal(rationales[GOAL], task)) != rationales[GOAL]:
            rationales = [*rationales]
            rationales[GOAL] = grounded
    if "goal_filter" in rules:
        afford = afford_goal_objects(afford, rationales, achieved, pinned="pinned_steps" in rules)
    return afford_end(afford, rationales, achieved) if "end_check" in rules else (
        None if afford is None else list(afford))
