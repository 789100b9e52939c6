"""The affordance of the goal: End only once the KG shows Φ_R's sub-goal and the goal done, and the plans
on objects only as the goal calls for them. Plain logic, no rclpy.

Two End checks, both on what Φ_R itself wrote, so they work the same for a templated goal and a human
instruction (the oracle answers the goal query with the goal's template either way, so Φ_R learns to):

* **The sub-goal.** Every task of the oracle's sub-goal vocabulary (``QUERIES``' sub-goal rationale) ends
  with one of two forms: ``put X in Y`` (an X in or on a Y) and ``turn on L`` (the lamp L on). While Φ_R
  names one of these as the current sub-goal and the step's retrieved triples do not show it (``X In Y``
  / ``X On Y``, ``L Is On``, type names compared case-blind), ``End`` is not afforded.
* **The goal.** When Φ_R's goal rationale is one of ALFWorld's goal templates (``alfworld/agents/
  environment/goal_library``'s ``templates``, plain and sliced, the ones ``deder_training.sim.procgen``
  writes), every condition of that goal must be shown: ``heat some egg and put it in countertop`` needs
  ``Egg Is Hot`` and ``Egg In/On CounterTop``; ``put two X in Y`` a count of at least two (``X On Y x2``);
  a movable receptacle ``X In M`` and ``M In Y``; ``look at X under the L`` ``Agent Holding X``,
  ``L Is On`` and L at the agent's receptacle (ALFWorld's goal wants the lamp where the agent
  stands); a sliced object also ``X Is Sliced``. A goal text that matches no template (a blanked
  slot, free text) is not checked.

Any other text leaves ``End`` as it was. A templated goal also names what the agent picks up
(``goal_objects``: the object, the movable receptacle, a slicer for a sliced goal) and where each goes
(``goal_places``); ``afford_goal_objects`` drops every other ``PickupObject`` and the pickup of what
already lies where it goes, every ``PutObject`` of those elsewhere (and the object's before its state and slicing show), and any heat, cool, clean, slice
or toggle the goal does not ask for, and where the KG pins the expert's next plan down (``_next_steps``:
the put of what is carried ready at its place, a sliced goal's knife, cut and knife put, the pickup of
the goal's object lying here, the heat at the station) keeps only that; ``goal_afford`` applies the End checks and these, on the task
itself when it is a goal template and on Φ_R's goal rationale otherwise. Not in the paper: the simulator, like ALFWorld, wins an episode the
moment its goal holds, so an End written before that only ends the episode early; on a robot End is the
agent's own "done", and these checks keep it from declaring done on what it has not seen.

Checked against the expert: every End in a procedural D_exp passes both checks on the step's retrieved
subgraph (``tests/test_subgoals.py``).
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Collection, Iterable, Sequence

from deder_msgs_py import instruction
from deder_msgs_py.grounding import LAMPS, ground_phrases, ground_task, named_objects
from deder_msgs_py.plans import SLICER_PLACES, SLICERS
from deder_msgs_py.prompts import QUERY_NAMES, is_count_suffix

GOAL = QUERY_NAMES.index("goal")
SUBGOAL = QUERY_NAMES.index("subgoal")
_CHECKED = (re.compile(r"put \S+ in \S+"), re.compile(r"turn on \S+"))
_STATES = {"clean": "clean", "heat": "hot", "hot": "hot", "cool": "cool"}

# ALFWorld's goal templates as patterns over the normalised goal text, the more specific first (``put a hot
# x in y`` before ``put a x in y``; ``put sliced x in y`` before the movable ``put x m in y``). Named
# groups: o object, r receptacle, m movable receptacle, l lamp, s a state word, sl "sliced"/"slice of".
_GOALS: tuple[tuple[str, re.Pattern[str]], ...] = tuple((kind, re.compile(pattern)) for kind, pattern in (
    ("two", r"put two (?P<sl>sliced )?(?P<o>\S+) in (?P<r>\S+)"),
    ("two", r"find two (?P<sl>sliced )?(?P<o>\S+) and put them in (?P<r>\S+)"),
    ("look", r"look at (?P<sl>sliced )?(?P<o>\S+) under the (?P<l>\S+)"),
    ("look", r"examine the (?P<sl>sliced )?(?P<o>\S+) with the (?P<l>\S+)"),
    ("state", r"put a (?P<s>clean|hot|cool) (?P<sl>slice of )?(?P<o>\S+) in (?P<r>\S+)"),
    ("state", r"(?P<s>clean|heat|cool) some (?P<sl>sliced )?(?P<o>\S+) and put it in (?P<r>\S+)"),
    ("movable", r"put (?P<sl>sliced )?(?P<o>\S+) in a (?P<m>\S+) and then put them in (?P<r>\S+)"),
    ("movable", r"put a (?P<m>\S+) of (?P<sl>sliced )?(?P<o>\S+) in (?P<r>\S+)"),
    ("simple", r"put (?:a|some) (?P<o>\S+) (?:in|on) (?P<r>\S+)"),
    ("simple", r"(?P<sl>slice) (?P<o>\S+) and put in (?P<r>\S+)"),
    ("simple", r"put (?P<sl>sliced )(?P<o>\S+) in (?P<r>\S+)"),
    ("movable", r"put (?P<sl>sliced )?(?P<o>\S+) (?P<m>\S+) in (?P<r>\S+)"),
))


def _normal(text: str) -> str:
    return " ".join(str(text).lower().split()).rstrip(".").strip()


def achieved_subgoals(triples: Iterable[Sequence[str]]) -> frozenset[str]:
    """What the triples show done, lower case: ``put x in y`` for every ``X In Y`` or ``X On Y`` (and
    ``put two x in y`` where its count suffix is 2 or more), ``turn on l`` for every ``L Is On``, ``x is
    s`` for every other ``X Is S`` (hot, cool, clean, sliced, open), ``holding x`` for ``Agent Holding X``,
    ``near x`` for an X in or on the receptacle the agent is at, ``at r`` for that receptacle."""
    triples = list(triples)
    at = {str(o).lower() for s, r, o in triples if str(s) == "Agent" and str(r) == "At"}
    done = set()
    for subject, relation, obj in triples:
        words = str(obj).split()
        names = [w for w in words if not is_count_suffix(w)]
        if len(names) != 1:
            continue
        count = max([int(w[1:]) for w in words if is_count_suffix(w)], default=1)
        s, r, o = str(subject).lower(), str(relation).lower(), names[0].lower()
        if r in ("in", "on"):
            done.add(f"put {s} in {o}")
            if o in at:
                done.add(f"near {s}")
            if count >= 2:
                done.add(f"put two {s} in {o}")
        elif r == "is":
            done.add(f"turn on {s}" if o == "on" else f"{s} is {o}")
        elif r == "holding" and s == "agent":
            done.add(f"holding {o}")
        elif r == "at" and s == "agent":
            done.add(f"at {o}")
    return frozenset(done)


def _goal_match(goal: str) -> tuple[str, dict[str, str]] | None:
    """(kind, named groups) of the first goal template ``goal`` matches, or None."""
    text = _normal(goal)
    for kind, pattern in _GOALS:
        found = pattern.fullmatch(text)
        if found is not None:
            return kind, found.groupdict()
    return None


def goal_conditions(goal: str) -> frozenset[str] | None:
    """The conditions (in ``achieved_subgoals``' words) of a templated goal text, or None for any other
    text: ``heat some egg and put it in countertop`` -> {``egg is hot``, ``put egg in countertop``}."""
    matched = _goal_match(goal)
    if matched is None:
        return None
    kind, g = matched
    o = g["o"]
    needs = {f"{o} is sliced"} if g.get("sl") else set()
    if kind == "two":
        needs.add(f"put two {o} in {g['r']}")
    elif kind == "look":
        needs |= {f"holding {o}", f"turn on {g['l']}", f"near {g['l']}"}  # ALFWorld: the lamp where the agent is
    elif kind == "state":
        needs |= {f"{o} is {_STATES[g['s']]}", f"put {o} in {g['r']}"}
    elif kind == "movable":
        needs |= {f"put {o} in {g['m']}", f"put {g['m']} in {g['r']}"}
    else:
        needs.add(f"put {o} in {g['r']}")
    return frozenset(needs)


def goal_objects(goal: str) -> frozenset[str] | None:
    """What a templated goal has the agent pick up, lower case: the object, the movable receptacle, and
    for a sliced goal the slicers (``SLICERS``); None for a goal text that matches no template."""
    matched = _goal_match(goal)
    return None if matched is None else _objects(matched[1])


def _objects(g: dict[str, str]) -> frozenset[str]:
    return frozenset({g["o"], *([g["m"]] if g.get("m") else []), *(k.lower() for k in SLICERS if g.get("sl"))})


def shows_done(subgoal: str, achieved: Collection[str]) -> bool:
    """False only for a checkable sub-goal (``put X in Y``, ``turn on L``) that ``achieved`` lacks."""
    text = _normal(subgoal)
    if any(form.fullmatch(text) for form in _CHECKED):
        return text in achieved
    return True


def shows_goal(goal: str, achieved: Collection[str]) -> bool:
    """False only for a templated goal (``goal_conditions``) with a condition that ``achieved`` lacks."""
    needs = goal_conditions(goal)
    return needs is None or needs <= set(achieved)


def afford_end(afford: Collection[str] | None, rationales: Sequence[str],
               achieved: Collection[str] | None) -> list[str] | None:
    """``afford`` without ``End`` when the sub-goal or the goal rationale of ``rationales`` is not shown
    done in ``achieved``; unchanged when either is None (no restriction, no check) or the set has
    neither slot."""
    if afford is None or achieved is None:
        return None if afford is None else list(afford)
    if len(rationales) <= SUBGOAL:  # not a whole rationale set: neither slot is checked
        return list(afford)
    if shows_done(rationales[SUBGOAL], achieved) and shows_goal(rationales[GOAL], achieved):
        return list(afford)
    return [plan for plan in afford if plan.strip() != "End"]


def goal_places(goal: str) -> dict[str, frozenset[str]] | None:
    """Where a templated goal has the agent put what it carries, lower case: the object into the movable
    receptacle (movable goals) or the target, the movable receptacle into the target, and the object of
    a ``look at`` goal nowhere; None for a goal text that matches no template."""
    matched = _goal_match(goal)
    return None if matched is None else _places(*matched)


def _places(kind: str, g: dict[str, str]) -> dict[str, frozenset[str]]:
    if kind == "look":
        return {g["o"]: frozenset()}
    if kind == "movable":
        return {g["o"]: frozenset({g["m"]}), g["m"]: frozenset({g["r"]})}
    return {g["o"]: frozenset({g["r"]})}


_STATE_VERBS = {"HeatObject": "hot", "CoolObject": "cool", "CleanObject": "clean"}
_SLICERS = frozenset(k.lower() for k in SLICERS)
_SLICER_PLACES = {k.lower(): frozenset(r.lower() for r in rs) for k, rs in SLICER_PLACES.items()}


def afford_goal_objects(afford: Collection[str] | None, rationales: Sequence[str],
                        achieved: Collection[str] | None = None) -> list[str] | None:
    """``afford`` without the plans on objects that the templated goal rationale of ``rationales`` does not
    call for: ``PickupObject X R`` of an X it does not name (``goal_objects``), or of an X already where
    the goal puts it (the mug of a movable goal off its shelf, the pencil out of the mug) unless the goal
    still asks for a state or a slicing the KG does not show (not for two objects); ``PutObject X R`` of an X
    it names somewhere else than where it goes (``goal_places``; what it does not name may be put down
    anywhere), and, with ``achieved``, the goal object's put before the KG shows the state or the slicing
    the goal asks for; for a movable goal, the receptacle's pickup or put before the KG shows the object in
    it (carried empty, it could only go to the target, where the object cannot follow it with the agent's
    one hand full), once it does the pickup of another object, and, while the agent's hands are empty at
    such a receptacle, anything but its pickup; while the agent holds what is ready to go where it goes and
    stands at that place, anything but putting it there, or opening the place first when the KG affords
    only that (shut); a heat, cool or clean other than the goal's on its object; ``SliceObject`` of
    anything but a sliced goal's object, and once the KG shows it cut; before that, the object's pickup
    and the knife's put; ``ToggleObject`` of anything but a ``look at`` goal's lamp. With ``achieved``,
    where the KG pins the expert's next plan down, only that plan (``_next_steps``). Unchanged for a goal
    that matches no template, a partial rationale set or no restriction (None)."""
    if afford is None or len(rationales) <= GOAL:
        return None if afford is None else list(afford)
    matched = _goal_match(rationales[GOAL])
    if matched is None:
        return list(afford)
    kind, g = matched
    wanted, places = _objects(g), _places(kind, g)
    o, state = g["o"], _STATES.get(g.get("s") or "")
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
    if done is None:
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
                achieved: Collection[str] | None, task: str | None = None) -> list[str] | None:
    """The afforded plans that fit the goal: no ``End`` before the KG shows it done (``afford_end``), and
    no pickup or put it does not use (``afford_goal_objects``). What the planner decodes over.

    The goal is Φ_R's goal rationale, or ``task`` itself when the task is one of the goal templates (an
    ALFWorld templated goal says exactly what is to be done; a human instruction does not, and Φ_R's
    rationale stands in for it, made to agree with what the instruction's words say (``ground_goal``)."""
    if task is not None and len(rationales) > GOAL:
        if _goal_match(task) is not None:
            rationales = [*rationales]
            rationales[GOAL] = task
        elif (grounded := ground_goal(rationales[GOAL], task)) != rationales[GOAL]:
            rationales = [*rationales]
            rationales[GOAL] = grounded
    return afford_end(afford_goal_objects(afford, rationales, achieved), rationales, achieved)


def instruction_goal(task: str, rationales: Sequence[str]) -> str | None:
    """The goal template a human instruction ``task`` reads as: Φ_R's goal rationale grounded on its
    words (``ground_goal``), when that is a templated goal; None for a task that is a template itself
    or a goal rationale that grounds to none."""
    if _is_template(task) or len(rationales) <= GOAL:
        return None
    goal = ground_goal(rationales[GOAL], task)
    return _normal(goal) if _goal_match(goal) is not None else None


_KNIVES = frozenset({"Knife", "ButterKnife"})


def _is_template(task: str) -> bool:
    """Whether ``task`` is a goal template, no slot of it a word that names a state: ``put chilled bowl in
    cabinet`` matches the form ``put <object> <receptacle> in <receptacle>`` but is a person's words."""
    matched = _goal_match(task)
    if matched is None:
        return False
    state_words = set().union(*instruction.STATE_WORDS.values())
    return not any(matched[1].get(k) in state_words for k in ("o", "r", "m", "l"))


@functools.lru_cache(maxsize=1024)
def ground_goal(goal: str, task: str) -> str:
    """Φ_R's templated ``goal`` made to agree with what ``task``'s words say (``deder_msgs_py.instruction``).

    Each slot is Φ_R's where the words agree with it or say nothing, and the words' otherwise:
    the object, when the words do not name Φ_R's, is the first carriable type they name
    (``grounding.named_objects``: ``put a keychain in sofa`` for ``Place a newspaper on a couch`` ->
    ``put a newspaper in sofa``), and with none the goal is "" (no goal rule applies, as for free text);
    the state is the one the words name (``Put a cold egg in the microwave``: cool, not hot) or a station
    on the way implies (``instruction.station_state``), and a plain put becomes a state goal when they
    name one; a state they neither name nor imply is dropped; the receptacle, when the words put the
    object to another one last (``instruction.said_target``), is that one; a slice only when they ask for
    one; a plain put of two when they count two or name the object in the plural, and a put of two a
    plain put when they name it as one thing; a movable receptacle only when they name it. A goal of no
    template is returned as it is. Cached: asked at every step of an episode, whose
    instruction does not change and whose goal rationale seldom does."""
    matched = _goal_match(goal)
    if matched is None:
        return goal
    kind, g = matched[0], dict(matched[1])
    named_types = {t.lower() for t in ground_task(task)}
    lamps = [t for t in LAMPS if t.lower() in named_types]
    if lamps and kind != "look":
        # words that name a lamp ask to look at the object under it: over ALFRED's train annotations, 2,205
        # of the 2,221 that name one are look goals (16 of the 18,774 others); "the lamp" names either kind,
        # read as the more frequent DeskLamp (1,236 look annotations, against 969 with a FloorLamp) until
        # the room shows its lamp (``seen_lamp_goal``)
        kind, g = "look", {"o": g["o"], "sl": g.get("sl"), "l": "desklamp"}
    if kind == "look" and len(lamps) == 1:
        g["l"] = lamps[0].lower()  # one kind named alone: 124 of 124 such ALFRED train annotations
    if kind == "movable" and g["o"] not in named_types and g.get("m") in named_types and \
            [t.lower() for t in named_objects(task) if t.lower() not in {g.get("r"), g.get("l")}] == [g["m"]]:
        # the words carry Φ_R's movable receptacle alone (``put a plate of lettuce in diningtable`` for
        # ``Put a clean plate on the counter``): it is the object of a plain goal
        kind, g["o"], g["m"] = "simple", g["m"], None
    if g["o"] not in named_types:
        others = {g.get(k) for k in ("r", "m", "l")}
        candidates = [t.lower() for t in named_objects(task) if t.lower() not in others]
        if not candidates:
            return ""
        g["o"] = candidates[0]
    if g["o"] in {"knife", "butterknife"} and all(set(c) == _KNIVES for _, _, c in ground_phrases(task)
                                                  if _KNIVES & set(c)):
        # a bare "knife": ALFRED's ButterKnife more often than its Knife (the train annotations of a knife goal
        # that say only "knife": 372 against 295), and Φ_R's pick between the two is a guess (kitchens hold both)
        g["o"] = "butterknife"
    if kind == "movable" and g.get("m") not in named_types:
        # a movable receptacle the words do not name: 490 of ALFRED train's 3,244 movable-goal annotations
        # do not name theirs, against 17,781 annotations of the other goals (and ALFWorld has none)
        kind, g["m"] = "simple", None
    if kind == "two" and instruction.says_one(task, g["o"]):
        kind = "simple"
    named = instruction.said_states(task)
    if kind == "two" and len(named) == 1 and not instruction.says_two(task, g["o"]):
        kind = "simple"  # a state named and two not counted: no ALFRED goal of two has a state
    if named:
        state = next(iter(named)) if len(named) == 1 else None  # two named: Φ_R's
    else:
        state = instruction.station_state(task, g["o"])
    if state is not None and kind in ("state", "simple"):
        kind, g["s"] = "state", state
    elif not named and kind == "state":
        # a state the words neither name nor imply is Φ_R's guess: over ALFRED's train annotations, 952 of
        # the 8,729 state goals name no state, against 12,121 of the 12,296 others; a put of two (no
        # ALFRED goal of two has a state) follows below when the words count two
        kind, g["s"] = "simple", None
    target = instruction.said_target(task, _STATES.get(g.get("s") or ""), g["o"])
    if g.get("r") and target and g["r"] not in {t.lower() for t in target}:
        g["r"] = target[0].lower()
    if g.get("sl") and not instruction.says_slice(task):
        g["sl"] = None
    if kind == "simple" and instruction.says_two(task, g["o"]):
        kind = "two"
    grounded = render_goal(kind, g)
    return goal if _slots(_goal_match(grounded)) == _slots(matched) else grounded


def seen_lamp_goal(goal: str, instruction: str, seen_types: Iterable[str]) -> str | None:
    """A look goal whose lamp ``instruction``'s words leave open, made to name the lamp the agent has seen.

    People write "the lamp" or "the light" for ALFRED's DeskLamp and FloorLamp alike, so the lamp of a
    goal read from such words (``instruction_goal``) is Φ_R's guess, and a room has the one kind or the
    other. When ``goal`` is a look goal, ``instruction`` does not name its lamp alone, and ``seen_types``
    (the KG's entity types) hold exactly one lamp type and not the goal's, returns the goal with that lamp:
    ``look at alarmclock under the floorlamp`` for ``look at the clock under the lamp``, with a DeskLamp
    seen -> ``look at alarmclock under the desklamp``. None otherwise: a templated task names its lamp
    alone and is never changed."""
    matched = _goal_match(goal)
    if matched is None or matched[0] != "look":
        return None
    g = dict(matched[1])
    said = [t.lower() for t in ground_task(instruction) if t in LAMPS]
    seen = {t.lower() for t in seen_types if t in LAMPS}
    if said == [g["l"]] or g["l"] in seen or len(seen) != 1:
        return None
    return render_goal("look", {**g, "l": seen.pop()})


def seen_target_goal(goal: str, task: str, seen_types: Iterable[str]) -> str | None:
    """A goal whose receptacle the words of ``task`` name ambiguously, made to name the one the room has.

    ``the table`` is a DiningTable, a SideTable, a CoffeeTable or a Desk (``grounding.ALIASES``), and the goal
    read from such words (``instruction_goal``) takes Φ_R's pick or the most frequent. ALFWorld's first
    observation lists the room's receptacles, so the KG knows which of them the room holds. When the
    words' target (``instruction.said_target``) has several candidates, the goal's receptacle is one of
    them but not in ``seen_types`` (the KG's entity types), and exactly one candidate is, returns the goal
    with that one: ``put a hot mug in diningtable`` for ``Put a heated mug down on a table`` in a room with
    a side table and no dining table -> ``put a hot mug in sidetable``. None otherwise: a templated task
    names its receptacle alone and is never changed."""
    matched = _goal_match(goal)
    if matched is None or not matched[1].get("r"):
        return None
    kind, g = matched[0], dict(matched[1])
    target = instruction.said_target(task, _STATES.get(g.get("s") or ""), g["o"]) or ()
    candidates = {t.lower() for t in target}
    seen = candidates & {t.lower() for t in seen_types}
    if len(candidates) < 2 or g["r"] not in candidates or g["r"] in seen or len(seen) != 1:
        return None
    return render_goal(kind, {**g, "r": seen.pop()})


def _slots(matched: tuple[str, dict[str, str]] | None) -> tuple | None:
    """A match's kind and slots, with the spellings of one goal made the same (``heat``: hot)."""
    if matched is None:
        return None
    kind, g = matched
    return kind, g["o"], g.get("r"), g.get("m"), g.get("l"), _STATES.get(g.get("s") or ""), bool(g.get("sl"))


def render_goal(kind: str, g: dict[str, str | None]) -> str:
    """The goal text of ``kind`` with the slots ``g`` (``_goal_match``'s groups), in the first form
    ``_GOALS`` lists for it: ("state", o=egg, s=hot, r=fridge) -> ``put a hot egg in fridge``."""
    sliced = "sliced " if g.get("sl") else ""
    if kind == "two":
        return f"put two {sliced}{g['o']} in {g['r']}"
    if kind == "look":
        return f"look at {sliced}{g['o']} under the {g['l']}"
    if kind == "state":
        return f"put a {_STATES[g['s']]} {'slice of ' if g.get('sl') else ''}{g['o']} in {g['r']}"
    if kind == "movable":
        return f"put {sliced}{g['o']} in a {g['m']} and then put them in {g['r']}"
    return f"put {sliced}{g['o']} in {g['r']}" if sliced else f"put a {g['o']} in {g['r']}"
