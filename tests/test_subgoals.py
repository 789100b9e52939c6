"""End's affordance (deder_task.end_checks, deder_task.goal_affordance): End only while the KG shows Φ_R's
sub-goal and its templated goal done; never against an End the expert wrote; the same rule in process
(DederPolicy) and in planner_node's facts."""

from __future__ import annotations

import collections

import pytest
from deder_task.end_checks import achieved_subgoals, afford_end, shows_done, shows_goal
from deder_task.goal_affordance import afford_goal_objects, goal_afford
from deder_task.goal_grounding import ground_goal
from deder_task.goal_templates import GOAL, SUBGOAL, goal_conditions, goal_objects, goal_places

OBJECT_VERBS = ("PickupObject", "PutObject", "HeatObject", "CoolObject", "CleanObject", "SliceObject", "ToggleObject")
TRIPLES = [("Agent", "At", "CounterTop"), ("Egg", "In", "Fridge"), ("Apple", "On", "CounterTop x2"),
           ("FloorLamp", "Is", "On"), ("Fridge", "Is", "Open"), ("Agent", "Did", "PutObject Egg Fridge")]


def _rationales(subgoal: str, goal: str = "free text of a goal") -> list[str]:
    return [goal, "Agent At CounterTop", "none", subgoal, "none", "none", "End"]


def test_the_triples_name_the_sub_goals_they_show_done() -> None:
    done = achieved_subgoals(TRIPLES)
    assert done == {"put egg in fridge", "put apple in countertop", "put two apple in countertop",
                    "turn on floorlamp", "fridge is open", "near apple", "at countertop"}  # the apples lie where the agent is
    assert shows_done("put Egg in  Fridge", done) and not shows_done("put egg in countertop", done)
    assert not shows_done("turn on desklamp", done) and shows_done("turn on floorlamp", done)
    for unchecked in ("heat egg", "pick up egg", "", "put down knife", "free text of a teacher"):
        assert shows_done(unchecked, done)


def test_end_leaves_the_afforded_plans_while_the_sub_goal_is_not_shown() -> None:
    afford = ["GotoLocation CounterTop", "PickupObject Egg Fridge", "End"]
    done = achieved_subgoals(TRIPLES)
    assert afford_end(afford, _rationales("put egg in countertop"), done) == afford[:2]
    assert afford_end(afford, _rationales("put egg in fridge"), done) == afford
    assert afford_end(afford, _rationales("cool egg"), done) == afford  # a form the KG cannot check
    assert afford_end(afford, _rationales("put egg in countertop"), None) == afford  # no facts: no check
    assert afford_end(None, _rationales("put egg in countertop"), done) is None  # no restriction at all
    assert afford_end(afford, ["only", "three", "slots"], done) == afford  # no sub-goal slot
    assert (GOAL, SUBGOAL) == (0, 3)


@pytest.mark.parametrize(("goal", "needs"), [
    ("put a pen in desk.", {"put pen in desk"}),
    ("put some pen on desk", {"put pen in desk"}),
    ("put two apple in fridge", {"put two apple in fridge"}),
    ("find two sliced bread and put them in countertop.", {"put two bread in countertop", "bread is sliced"}),
    ("examine the keychain with the floorlamp", {"holding keychain", "turn on floorlamp", "near floorlamp"}),
    ("look at sliced apple under the desklamp", {"holding apple", "turn on desklamp", "near desklamp", "apple is sliced"}),
    ("heat some egg and put it in countertop", {"egg is hot", "put egg in countertop"}),
    ("put a hot slice of potato in sinkbasin", {"potato is hot", "potato is sliced", "put potato in sinkbasin"}),
    ("put a clean cloth in countertop", {"cloth is clean", "put cloth in countertop"}),
    ("cool some sliced lettuce and put it in diningtable", {"lettuce is cool", "lettuce is sliced",
                                                           "put lettuce in diningtable"}),
    ("put remotecontrol in a box and then put them in armchair", {"put remotecontrol in box", "put box in armchair"}),
    ("put a plate of egg in fridge", {"put egg in plate", "put plate in fridge"}),
    ("put tissuebox box in armchair", {"put tissuebox in box", "put box in armchair"}),
    ("slice apple and put in diningtable", {"apple is sliced", "put apple in diningtable"}),
    ("put sliced apple in diningtable", {"apple is sliced", "put apple in diningtable"}),
])
def test_a_templated_goal_gives_its_conditions(goal: str, needs: set[str]) -> None:
    assert goal_conditions(goal) == needs


def test_every_template_of_every_task_type_parses() -> None:
    """Each of ALFWorld's templates (procgen's, plain and sliced) gives the goal's own conditions."""
    from deder_training.sim.procgen import describe_goal, template_count
    from deder_training.sim.task import TASK_TYPES, Goal

    for task_type in TASK_TYPES:
        for sliced in (False, True):
            goal = Goal(task_type, "Apple", "CounterTop", "Bowl", "DeskLamp", sliced)
            for variant in range(template_count(goal)):
                needs = goal_conditions(describe_goal(goal, variant))
                assert needs is not None and ("apple is sliced" in needs) == sliced, (task_type, variant, needs)
                assert any("apple" in n for n in needs)


def test_end_waits_for_every_condition_of_the_goal() -> None:
    afford = ["GotoLocation Fridge", "End"]
    goal = "heat some egg and put it in fridge"
    rationales = _rationales("pick up apple", goal)  # an unchecked sub-goal: only the goal decides
    assert afford_end(afford, rationales, achieved_subgoals(TRIPLES)) == afford[:1]  # the egg is not hot
    hot = achieved_subgoals([*TRIPLES, ("Egg", "Is", "Hot")])
    assert shows_goal(goal, hot) and afford_end(afford, rationales, hot) == afford
    for unchecked in ("", "free text of a teacher", "put the keys on the couch"):
        assert shows_goal(unchecked, set())
    two = "put two apple in countertop"
    assert shows_goal(two, achieved_subgoals(TRIPLES))
    assert not shows_goal(two, achieved_subgoals([("Apple", "On", "CounterTop")]))
    # a look goal wants the lamp on where the agent stands, holding the object
    look = "look at book under the desklamp"
    lit = [("Agent", "Holding", "Book"), ("DeskLamp", "Is", "On"), ("DeskLamp", "On", "SideTable")]
    assert not shows_goal(look, achieved_subgoals([*lit, ("Agent", "At", "DiningTable")]))
    assert shows_goal(look, achieved_subgoals([*lit, ("Agent", "At", "SideTable")]))


def test_only_what_the_goal_uses_is_picked_up_and_put_where_it_goes() -> None:
    """A templated goal names what the agent picks up (the object, a movable receptacle, a slicer for a
    sliced goal), where each goes, and what is heated, cooled, cleaned, sliced or switched on. Any other
    such plan, and a put of those elsewhere or before the goal's state shows, leaves the afforded plans;
    what the goal does not name may be put down anywhere; free text restricts nothing."""
    assert goal_objects("put a pen in desk.") == {"pen"}
    assert goal_objects("put a mug of sliced apple in fridge") == {"mug", "apple", "knife", "butterknife"}
    assert goal_objects("put pencil in a bowl and then put them in shelf") == {"pencil", "bowl"}
    assert goal_objects("look at keychain under the floorlamp") == {"keychain"}
    assert goal_objects("tidy the room") is None and goal_places("tidy the room") is None
    assert goal_places("put pencil in a bowl and then put them in shelf") == {"pencil": {"bowl"}, "bowl": {"shelf"}}
    assert goal_places("heat some egg and put it in countertop") == {"egg": {"countertop"}}
    assert goal_places("examine the keychain with the floorlamp") == {"keychain": set()}
    afford = ["PickupObject KeyChain Sofa", "PickupObject CreditCard Sofa", "GotoLocation Desk", "End"]
    look = ["look at keychain under the floorlamp", "", "", "pick up keychain", "", "", "PickupObject"]
    assert afford_goal_objects(afford, look) == ["PickupObject KeyChain Sofa", "GotoLocation Desk", "End"]
    assert afford_goal_objects(["PutObject KeyChain Sofa", "End"], look) == ["End"]  # a look goal carries it
    movable = ["put pencil in a mug and then put them in shelf", *look[1:]]
    puts = ["PutObject Pencil Shelf", "PutObject Pencil Mug", "PutObject CD Shelf", "PutObject Mug Shelf",
            "PutObject Mug Desk"]
    assert afford_goal_objects(puts, movable) == ["PutObject Pencil Mug", "PutObject CD Shelf", "PutObject Mug Shelf"]
    assert afford_goal_objects(["ToggleObject FloorLamp", "ToggleObject DeskLamp", "SliceObject KeyChain",
                                "HeatObject KeyChain Microwave"], look) == ["ToggleObject FloorLamp"]
    heat = ["put a hot slice of apple in fridge", *look[1:]]
    steps = ["HeatObject Apple Microwave", "CoolObject Apple Fridge", "HeatObject Mug Microwave",
             "SliceObject Apple", "SliceObject Bread", "ToggleObject DeskLamp", "PutObject Apple Fridge"]
    assert afford_goal_objects(steps, heat) == ["HeatObject Apple Microwave", "SliceObject Apple", "PutObject Apple Fridge"]
    # with the KG's facts, the apple goes into the fridge only once it shows hot and sliced
    assert "PutObject Apple Fridge" not in afford_goal_objects(steps, heat, {"apple is hot"})
    assert "PutObject Apple Fridge" in afford_goal_objects(steps, heat, {"apple is hot", "apple is sliced"})
    # what already lies where the goal puts it stays there: a mug on its shelf; an apple in the fridge still
    # comes out while the KG does not show it hot; a pen in a drawer may have to join the other
    two = ["put two pen in drawer", *look[1:]]
    assert afford_goal_objects(["PickupObject Pen Drawer", "PickupObject Pen Desk"], two) == [
        "PickupObject Pen Drawer", "PickupObject Pen Desk"]
    assert afford_goal_objects(["PickupObject Mug Shelf", "PickupObject Pencil Shelf"], movable) == [
        "PickupObject Pencil Shelf"]
    hot = ["put a hot apple in fridge", *look[1:]]
    assert afford_goal_objects(["PickupObject Apple Fridge"], hot, set()) == ["PickupObject Apple Fridge"]
    assert afford_goal_objects(["PickupObject Apple Fridge"], hot, {"apple is hot"}) == []
    # a sliced goal: the whole apple stays where it lies until the cut
    assert afford_goal_objects(["PickupObject Apple Fridge"], heat, {"apple is hot"}) == []
    assert afford_goal_objects(["PickupObject Apple Fridge"], heat, {"apple is sliced"}) == ["PickupObject Apple Fridge"]
    assert afford_goal_objects(["PickupObject Apple Fridge"], heat, {"apple is hot", "apple is sliced"}) == []
    assert afford_goal_objects(afford, ["tidy the room", *look[1:]]) == afford
    assert afford_goal_objects(afford, look[:0]) == afford and afford_goal_objects(None, look) is None
    # a templated task is the goal, whatever Φ_R wrote; a human instruction leaves Φ_R's goal rationale
    wrong = ["put a creditcard in desk", *look[1:]]
    assert goal_afford(afford, wrong, None, "look at keychain under the floorlamp.") == afford_goal_objects(afford, look)
    assert goal_afford(afford, ["put a keychain in desk", *look[1:]], None, "Grab the keys and turn on the lamp") == [
        "PickupObject KeyChain Sofa", "GotoLocation Desk", "End"]
    # a templated goal rationale about an object the instruction does not name is about the one it names
    assert goal_afford(afford, wrong, None, "Grab the keys and turn on the lamp") == goal_afford(
        afford, ["put a keychain in desk", *look[1:]], None, "Grab the keys and turn on the lamp")
    # ... and when the instruction names nothing carriable, no goal rule applies
    assert goal_afford(afford, wrong, None, "Turn on the lamp by the desk") == afford
    # both rules at once: the wrong pickup goes, and End waits for the lamp
    assert goal_afford(afford[1:], look, achieved_subgoals(TRIPLES)) == ["GotoLocation Desk"]
    # and with empty hands where the keychain lies, its pickup is the one plan left
    assert goal_afford(afford, look, achieved_subgoals(TRIPLES)) == ["PickupObject KeyChain Sofa"]


@pytest.mark.parametrize(("goal", "task", "grounded"), [
    ("put a keychain in sofa", "Put the keys on the couch", "put a keychain in sofa"),  # named: kept
    ("put a keychain in sofa", "Place a newspaper on a couch", "put a newspaper in sofa"),
    ("heat some egg and put it in countertop.", "Put a heated potato on the counter",
     "put a hot potato in countertop"),  # a changed goal is written in its template's first form
    ("put two cd in drawer", "Move two pencils from the desk to the drawer", "put two pencil in drawer"),
    # the receptacle, the movable receptacle and the lamp are never the object, nor are static receptacles
    ("put pencil in a mug and then put them in desk", "Put a mug with a pen in it on the desk",
     "put pen in a mug and then put them in desk"),
    ("look at cd under the desklamp", "Turn on the desk lamp while holding a watch", "look at watch under the desklamp"),
    # the state the words name, and a plain put becomes a state goal when they name one
    ("put a hot egg in microwave", "Put a cold egg in the microwave.", "put a cool egg in microwave"),
    ("put a apple in diningtable", "Put a heated apple on the table.", "put a hot apple in diningtable"),
    ("put a hot potato in countertop", "Heat and chill a potato.", "put a hot potato in countertop"),  # two: Φ_R's
    # the receptacle the words put the object to, not the one it comes from, nor one that says where
    ("put a cellphone in dresser", "Take the blue cell phone from the dresser, put it on the bed",
     "put a cellphone in bed"),
    ("put two cd in shelf", "Move two CDs to the bottom drawer of the desk.", "put two cd in drawer"),
    ("put a cool plate in diningtable", "Chill the plate, then store it in the cabinet under the sink.",
     "put a cool plate in cabinet"),
    ("put a cellphone in dresser", "Put the phone on the dresser", "put a cellphone in dresser"),  # agrees: kept
    # a slice only when the words ask for one; two when they count two
    ("put a cool slice of lettuce in countertop", "Place a chilled head of lettuce on a counter.",
     "put a cool lettuce in countertop"),
    ("put a hot slice of bread in fridge", "Put a cooked slice of bread in the fridge.",
     "put a hot slice of bread in fridge"),
    ("put a cellphone in armchair", "Put both phones on the chair", "put two cellphone in armchair"),
    # no two-object goal has a state: two counted and no state named read as a put of two
    ("put a cool pan in countertop", "Place two pans on a counter.", "put two pan in countertop"),
    ("put a hot apple in countertop", "Put two heated apples on the counter", "put a hot apple in countertop"),
    # a state the words neither name nor imply is dropped; a station on the way implies its state
    ("put a cool tomato in microwave", "Put a tomato in the microwave.", "put a tomato in microwave"),
    ("put a hot fork in drawer", "Put a fork in the drawer.", "put a fork in drawer"),
    ("put a clean plate in cabinet", "Put the plate from the table inside the refrigerator, and then store it "
     "in the cabinet.", "put a cool plate in cabinet"),
    ("put a plate in cabinet", "Move a plate from the fridge to the cupboard", "put a plate in cabinet"),  # a source
    ("put a kettle in stoveburner", "Fill a tea kettle with water, put on stove top.",
     "put a clean kettle in stoveburner"),  # filling with water is ALFRED's clean
    # two only where the words do not name the object as one thing
    ("put two alarmclock in desk", "Put an alarm clock on the large desk.", "put a alarmclock in desk"),
    ("put two book in desk", "move the book from the bed to the desk", "put a book in desk"),
    ("put two keychain in dresser", "Put the keys on the dresser", "put two keychain in dresser"),  # keys: either
    # a movable receptacle only when the words name it
    ("put watch in a box and then put them in coffeetable", "Move a watch to the coffee table",
     "put a watch in coffeetable"),
    ("put pencil in a mug and then put them in desk", "Put a mug with a pencil in it on the desk",
     "put pencil in a mug and then put them in desk"),
    ("put a spraybottle in countertop", "Place a cleaner on the sink counter", "put a spraybottle in countertop"),
    # the state the words name holds over Φ_R's movable or two-object guess, which names none
    ("put a cup of fork in diningtable", "Place a rinsed fork on a counter.", "put a clean fork in countertop"),
    ("find two newspaper and put them in drawer", "Get wash rag wet and put it away in drawer.",
     "put a clean cloth in drawer"),
    # words that name a lamp ask for a look goal (DeskLamp for "the lamp", the kind named alone otherwise)
    ("put a bowl of cd in shelf", "Examine a bowl by the light of a lamp.", "look at bowl under the desklamp"),
    ("put a toiletpaper in desk", "Carry a purple pillow while turning on a floor lamp",
     "look at pillow under the floorlamp"),
    ("look at cd under the desklamp", "Turn on the floor lamp holding the disc", "look at cd under the floorlamp"),
    # a movable receptacle the words carry alone is the object of a plain goal
    ("put a plate of lettuce in diningtable", "Put a clean plate on the counter.", "put a clean plate in countertop"),
    # where the words put the object last wins over Φ_R's earlier one
    ("put two book in bed", "Transfer two books on the bed to the desk.", "put two book in desk"),
    ("put a spraybottle in cabinet", "Throw away the spray bottle.", "put a spraybottle in garbagecan"),
    # a bare "knife" is the ButterKnife (the more frequent meaning); a knife by its look, or a butter knife, is not
    ("put a clean knife in drawer", "Place a rinsed knife inside a drawer.", "put a clean butterknife in drawer"),
    ("put a knife in countertop", "Put the yellow knife on the counter", "put a knife in countertop"),
    ("put a clean knife in drawer", "Put a clean butter knife in a drawer.", "put a clean butterknife in drawer"),
    ("put a clean spoon in diningtable", "Put a clean large metal spoon on the round white table.",
     "put a clean ladle in diningtable"),
    ("put two watch in sidetable", "Put two watches on the tv stand.", "put two watch in dresser"),
    ("put a hot egg in sinkbasin", "Place a heated egg on the kitchen island.", "put a hot egg in diningtable"),
    ("put a apple in fridge", "Open the fridge and close the microwave", ""),  # nothing carriable: no goal
    ("tidy up the room", "Place a newspaper on a couch", "tidy up the room"),  # no template: as it is
])
def test_a_goal_rationale_is_grounded_on_what_the_instruction_says(goal: str, task: str, grounded: str) -> None:
    assert ground_goal(goal, task) == grounded


def test_a_movable_receptacle_is_carried_only_with_the_object_in_it() -> None:
    """With the KG's facts, a movable goal's receptacle is neither picked up nor put before the object is
    in it; once it is, no second object is picked up, and with empty hands beside such a receptacle its
    pickup is the one plan left (the expert's next plan, where the policy walked off to an empty plate)."""
    movable = ["put egg in a plate and then put them in microwave", *[""] * 6]
    plans = ["PickupObject Plate CounterTop", "PutObject Plate Microwave", "PickupObject Egg SinkBasin",
             "GotoLocation CounterTop", "PutObject Egg Plate"]
    assert afford_goal_objects(plans, movable) == plans  # no KG facts: only the goal's places apply
    assert afford_goal_objects(plans, movable, {"holding cup"}) == plans[2:]
    assert afford_goal_objects(plans, movable, set()) == ["PickupObject Egg SinkBasin"]  # hands empty: the egg first
    packed = {"put egg in plate"}
    carried = ["PickupObject Plate CounterTop", "PutObject Plate Microwave", "GotoLocation CounterTop",
               "PutObject Egg Plate"]
    assert afford_goal_objects(plans, movable, packed) == carried
    assert afford_goal_objects(plans, movable, packed | {"near plate"}) == ["PickupObject Plate CounterTop"]
    # carried with the egg in it, the plate goes into the microwave it is at (the rule below)
    assert afford_goal_objects(plans, movable, packed | {"near plate", "holding plate"}) == ["PutObject Plate Microwave"]
    simple = ["put a egg in microwave", *[""] * 6]  # the other goals keep their pickups
    assert afford_goal_objects(plans, simple, packed | {"near plate", "holding cup"}) == [
        "PutObject Plate Microwave", "PickupObject Egg SinkBasin", "GotoLocation CounterTop"]


def test_what_is_carried_ready_is_put_where_it_goes_once_there() -> None:
    """Holding what is ready to go where the goal puts it, at that place: its put is the one plan left, or
    the place's opening while the KG affords only that (shut); not before the goal's state shows."""
    heat = ["heat some egg and put it in fridge", *[""] * 6]
    here = ["PutObject Egg Fridge", "GotoLocation CounterTop", "CloseObject Fridge", "PickupObject Egg Fridge"]
    shut = ["OpenObject Fridge", "GotoLocation CounterTop"]
    assert afford_goal_objects(here, heat, {"holding egg", "egg is hot"}) == ["PutObject Egg Fridge"]
    assert afford_goal_objects(shut, heat, {"holding egg", "egg is hot"}) == ["OpenObject Fridge"]
    # not yet hot: the put waits (as before) and the agent is not kept at the fridge
    assert afford_goal_objects(here, heat, {"holding egg"}) == here[1:]
    assert afford_goal_objects(shut, heat, {"holding egg"}) == shut
    # a movable goal: the box goes into the cabinet only with the statue in it
    box = ["put a box of statue in cabinet", *[""] * 6]
    plans = ["OpenObject Cabinet", "GotoLocation Dresser"]
    assert afford_goal_objects(plans, box, {"holding box", "put statue in box"}) == ["OpenObject Cabinet"]
    assert afford_goal_objects(plans, box, {"holding statue"}) == plans  # the statue goes into the box
    assert afford_goal_objects(here, heat) == ["PutObject Egg Fridge", "GotoLocation CounterTop",
                                                "CloseObject Fridge", "PickupObject Egg Fridge"]  # no KG facts


def test_the_knives_go_where_the_simulators_alfred_table_lets_them() -> None:
    """plans.SLICER_PLACES (robot side, no simulator) is ALFRED's table as the simulator reads it."""
    from deder_msgs_py.plans import SLICER_PLACES, SLICERS

    from deder_training.sim.scenes import default_catalog

    catalog = default_catalog()
    assert {k: catalog.compatible_receptacles(k) for k in SLICERS} == SLICER_PLACES


def test_where_the_kg_pins_the_next_step_down_only_that_plan_is_left() -> None:
    """With empty hands where the goal's object lies, its pickup (not one where it already goes); a sliced
    goal's knife before the cut, the cut with it in hand, the whole object and the knife's put not
    before; holding the object short of its state at the station, the heat (the expert's order)."""
    simple = ["put a butterknife in fridge", *[""] * 6]
    here = ["PickupObject ButterKnife CounterTop", "GotoLocation CounterTop", "OpenObject Drawer"]
    assert afford_goal_objects(here, simple, set()) == ["PickupObject ButterKnife CounterTop"]
    assert afford_goal_objects(here, simple, {"holding plate"}) == here  # hands full: not pinned
    assert afford_goal_objects(here, simple) == here  # no KG facts: no next-step rule
    two = ["put two butterknife in countertop", *[""] * 6]
    assert afford_goal_objects(here, two, set()) == here  # the first of two, at its place: not taken back
    sliced = ["put a hot slice of potato in sinkbasin", *[""] * 6]
    plans = ["PickupObject Potato GarbageCan", "PickupObject Knife GarbageCan", "GotoLocation SinkBasin"]
    assert afford_goal_objects(plans, sliced, set()) == ["PickupObject Knife GarbageCan"]
    assert afford_goal_objects(plans[::2], sliced, set()) == ["GotoLocation SinkBasin"]  # no whole potato
    cut = ["SliceObject Potato", "PutObject Knife GarbageCan", "GotoLocation SinkBasin"]
    assert afford_goal_objects(cut, sliced, {"holding knife"}) == ["SliceObject Potato"]
    assert afford_goal_objects(cut[1:], sliced, {"holding knife"}) == ["GotoLocation SinkBasin"]  # knife kept
    after = {"holding knife", "potato is sliced"}
    assert afford_goal_objects(cut, sliced, after) == cut[1:]  # no second cut; the knife goes down anywhere
    # beside the cut potato, the knife goes down here where a knife may go; not into a garbage can
    beside = after | {"near potato", "at garbagecan"}
    assert afford_goal_objects(cut, sliced, beside) == cut[1:]
    on_counter = ["PutObject Knife CounterTop", "GotoLocation SinkBasin"]
    assert afford_goal_objects(on_counter, sliced, after | {"near potato", "at countertop"}) == on_counter[:1]
    assert afford_goal_objects(plans, sliced, {"potato is sliced"}) == ["PickupObject Potato GarbageCan"]
    station = ["HeatObject Potato Microwave", "GotoLocation SinkBasin", "CloseObject Microwave"]
    assert afford_goal_objects(station, sliced, {"holding potato", "potato is sliced"}) == station[:1]
    assert afford_goal_objects(station, sliced, {"holding potato", "potato is sliced", "potato is hot"}) == station
    two_sliced = ["put two sliced potato in sinkbasin", *[""] * 6]  # one cut shows as both: no pin, cut again
    assert afford_goal_objects(cut, two_sliced, after) == cut


def test_every_end_of_the_expert_has_its_sub_goal_shown_in_the_subgraph() -> None:
    """Replayed through the KG stage (EpisodeKG, the default retrieval), the expert's End rows of
    procedural tasks of every type pass the check, and other steps with the same sub-goal do not."""
    from deder_kg_node.episode import EpisodeKG
    from deder_kg_node.graph import KGConfig

    from deder_training.data.expert_dataset import run_expert_episode, solvable_tasks
    from deder_training.teachers.oracle_teacher import oracle_rationales

    tasks, _ = solvable_tasks(14, seed=4)
    ends, blocked, goal_blocked, mid, pickups, pinned = collections.Counter(), 0, 0, 0, 0, 0
    for task in tasks:
        kg = EpisodeKG(KGConfig())
        kg.reset(task.description)
        for row in run_expert_episode(task).rows:
            done = achieved_subgoals(kg.observe(row["observation"], row["prev_plan"] or None))
            rationales = oracle_rationales(row)
            subgoal, goal = rationales[SUBGOAL], rationales[GOAL]
            assert goal_conditions(goal) is not None, goal  # the oracle writes the templated goal
            if row["plan"].split()[0] in OBJECT_VERBS:  # every such plan of the expert fits the goal
                assert afford_goal_objects([row["plan"]], rationales, done) == [row["plan"]], (task.task_id, row["plan"], goal)
                pickups += 1
            if row["plan"] != "End":  # and it survives the rules over all the KG affords, the next-step ones too
                kept = afford_goal_objects(kg.affordable_plans(), rationales, done)
                assert row["plan"] in kept, (task.task_id, row["plan"], goal, kept)
                pinned += len(kept) == 1
            if row["plan"] == "End":
                assert shows_done(subgoal, done), (task.task_id, subgoal, sorted(done))
                assert shows_goal(goal, done), (task.task_id, goal, sorted(goal_conditions(goal) - done))
                ends[task.task_type] += 1
            elif row["step"] > 0:
                blocked += not shows_done(subgoal, done)
                goal_blocked += not shows_goal(goal, done)
                mid += 1
    assert sum(ends.values()) == len(tasks) and len(ends) >= 5, ends
    assert blocked > len(tasks)  # the check is no tautology: mid-task, End would be refused
    assert goal_blocked == mid  # before the expert's End, no step shows the whole goal done
    assert pickups >= len(tasks)
    assert pinned >= 2 * len(tasks)  # the next-step rules leave one plan at many of the expert's steps


def test_the_in_process_policy_checks_end_on_its_subgraph() -> None:
    """deder_kg_factory reports the sub-goals V's triples show done; planning_stage drops End with them."""
    from deder_training.evaluation.deder_policy import deder_kg_factory, planning_stage

    kg_fn = deder_kg_factory()()
    task = "put some pen on desk."
    kg_fn(task, None, "You are in the middle of a room. Looking quickly around you, you see a desk 1, a garbagecan 1."
          "\n\nYour task is to: put some pen on desk.")
    kg_fn(task, "GotoLocation GarbageCan", "You arrive at loc 6. On the garbagecan 1, you see a pen 2.")
    held = kg_fn(task, "PickupObject Pen GarbageCan", "You pick up the pen 2 from the garbagecan 1.")
    assert "put pen in desk" not in held.achieved and "End" in held.afford
    kg_fn(task, "GotoLocation Desk", "You arrive at loc 2. On the desk 1, you see a cd 1.")
    placed = kg_fn(task, "PutObject Pen Desk", "You put the pen 2 in/on the desk 1.")
    assert "put pen in desk" in placed.achieved

    class Planner:  # records the afforded plans Φ_P is asked to choose among
        def generate(self, rationales, entities, avoid, afford=None):
            self.afford = afford
            return "End"

    planner = Planner()
    rationales = _rationales("put pen in desk", "put some pen on desk")
    planning_stage(planner, rationales, {"Pen", "Desk"}, (), held.afford, held.achieved)
    # no End yet, and the pen goes nowhere but the desk
    assert "End" not in planner.afford and set(planner.afford) == set(held.afford) - {"End", "PutObject Pen GarbageCan"}
    planning_stage(planner, rationales, {"Pen", "Desk"}, (), placed.afford, placed.achieved)
    assert "End" in planner.afford
    wrong_goal = _rationales("put pen in desk", "put two pen in desk")  # one pen on the desk
    planning_stage(planner, wrong_goal, {"Pen", "Desk"}, (), placed.afford, placed.achieved)
    assert "End" not in planner.afford
