"""``--translate-goal``: a human instruction read as the templated goal Φ_R's first goal rationale grounds
to, and the episode going on under that goal with the KG it has built so far."""


from deder_kg_node.graph import KGConfig
from deder_task.goal_grounding import instruction_goal
from deder_task.goal_templates import GOAL

from deder_training.commands.eval_command import serving_overrides
from deder_training.evaluation.deder_policy import DederPolicy, deder_kg_factory

ROOM = "You are in the middle of a room. Looking quickly around you, you see a countertop 1, a fridge 1, and a microwave 1."
RATIONALES = ["put a hot egg in microwave", "Agent At CounterTop", "none", "put egg in microwave", "none", "none",
              "GotoLocation Fridge"]


def test_an_instruction_reads_as_the_grounded_template() -> None:
    assert instruction_goal("Put a cold egg in the microwave.", RATIONALES) == "put a cool egg in microwave"
    assert instruction_goal("put a hot egg in microwave.", RATIONALES) is None  # a templated task is its own goal
    # words that only look like a template ("put <object> <receptacle> in <receptacle>") are read
    assert instruction_goal("put chilled egg in microwave", RATIONALES) == "put a cool egg in microwave"
    assert instruction_goal("Open the fridge", RATIONALES) is None  # nothing carriable named: no goal
    free = ["tidy the kitchen", *RATIONALES[1:]]
    assert instruction_goal("Put a cold egg in the microwave.", free) is None  # no template to ground
    assert instruction_goal("Put a cold egg in the microwave.", RATIONALES[:GOAL]) is None


def test_the_kg_goes_on_under_the_new_task() -> None:
    kg_fn = deder_kg_factory(KGConfig(encoder="lexical"))()
    human, goal = "Put a cold egg in the microwave.", "put a cool egg in microwave"
    kg_fn(human, None, f"{ROOM}\n\nYour task is to: {human}")
    kg_fn(human, "GotoLocation Fridge", "You arrive at loc 3. The fridge 1 is closed.")
    step = kg_fn(goal, "OpenObject Fridge", "You open the fridge 1. The fridge 1 is open. In it, you see a egg 1.")
    assert {"Fridge", "Microwave", "CounterTop", "Egg"} <= step.entities  # the graph of the steps before is kept
    assert ("Agent", "Task", goal) in step.subgraph and ("Agent", "Task", human.rstrip(".")) not in step.subgraph


class _Reasoner:
    def generate_batch(self, tasks, subgraphs):
        self.tasks = list(tasks)
        return [list(RATIONALES) for _ in tasks]


class _Planner:
    class config:  # noqa: N801 - the attribute the policy reads
        inputs = "rationales"

    def generate(self, rationales, entities, avoid, afford=None):
        return "GotoLocation Fridge"


def test_the_policy_goes_on_under_the_goal_only_when_set() -> None:
    human = "Put a cold egg in the microwave."
    for translate, task, after in ((True, human, "put a cool egg in microwave"), (False, human, human),
                                   (True, "put a hot egg in microwave.", "put a hot egg in microwave.")):
        reasoner = _Reasoner()
        policy = DederPolicy(reasoner, _Planner(), deder_kg_factory(KGConfig(encoder="lexical")),
                             translate_goal=translate)
        policy.reset(task)
        policy.act(f"{ROOM}\n\nYour task is to: {task}")
        assert reasoner.tasks == [task] and policy.task == after
        policy.act("You arrive at loc 3. The fridge 1 is closed.")
        assert reasoner.tasks == [after]  # Φ_R reads the goal from the second step on
        policy.reset(task)  # a new episode starts from its own instruction
        assert policy.task == task


def test_the_switch_is_on_by_default_and_a_flag_overrides_serving_json() -> None:
    """Unset, the flag keeps the policy's serving.json (on by default); `--translate-goal off` is an
    override that results.json records."""
    from deder_msgs_py.serving import Serving

    from deder_training.cli import build_parser

    for command in ("eval", "games"):
        base = [command, "--policy", "expert", *(["--split", "x"] if command == "games" else [])]
        args = build_parser().parse_args(base)
        assert args.translate_goal is None and Serving().translate_goal is True
        assert serving_overrides(args).get("translate_goal") is None
        off = build_parser().parse_args([*base, "--translate-goal", "off"])
        assert Serving().overridden(serving_overrides(off))[1] == {"translate_goal": False}
    policy = DederPolicy(_Reasoner(), _Planner(), deder_kg_factory(KGConfig(encoder="lexical")))
    assert policy.translate_goal


LAMP_ROOM = ("You are in the middle of a room. Looking quickly around you, you see a bed 1, a desk 1, a drawer 1, "
             "and a sidetable 1.")
LAMP_DESK = "You arrive at loc 14. On the desk 1, you see a alarmclock 2, a desklamp 1, and a pen 1."
FLOOR_GOAL = "look at alarmclock under the floorlamp"


def test_a_lamp_the_words_leave_open_is_the_one_the_room_has() -> None:
    from deder_task.goal_grounding import seen_lamp_goal

    human = "look at the clock under the lamp"
    assert seen_lamp_goal(FLOOR_GOAL, human, {"Desk", "DeskLamp"}) == "look at alarmclock under the desklamp"
    assert seen_lamp_goal("examine the alarmclock with the floorlamp", "Turn on the light, holding the clock",
                          {"DeskLamp"}) == "look at alarmclock under the desklamp"  # in the first form
    assert seen_lamp_goal(FLOOR_GOAL, FLOOR_GOAL, {"DeskLamp"}) is None  # a templated task names its lamp
    assert seen_lamp_goal(FLOOR_GOAL, "turn on the floor lamp holding the clock", {"DeskLamp"}) is None
    assert seen_lamp_goal(FLOOR_GOAL, human, {"Desk"}) is None  # no lamp seen yet
    assert seen_lamp_goal(FLOOR_GOAL, human, {"DeskLamp", "FloorLamp"}) is None  # the goal's lamp is there
    assert seen_lamp_goal("put a mug in desk", human, {"DeskLamp"}) is None  # not a look goal


class _LampReasoner:
    def generate_batch(self, tasks, subgraphs):
        self.tasks = list(tasks)
        return [[FLOOR_GOAL, "Agent At Desk", "none", "turn on floorlamp", "none", "none", "ToggleObject"]
                for _ in tasks]


def test_the_episode_takes_the_lamp_it_sees_and_only_for_open_words() -> None:
    """A human "lamp" read as FloorLamp (Φ_R's guess) becomes the DeskLamp on the desk once the KG has
    seen it: Φ_R is asked under that goal and constrained decoding may toggle it; a templated task
    naming the FloorLamp is never changed."""
    for task, after in (("look at the clock under the lamp", "look at alarmclock under the desklamp"),
                        (FLOOR_GOAL, FLOOR_GOAL)):
        reasoner = _LampReasoner()
        policy = DederPolicy(reasoner, _Planner(), deder_kg_factory(KGConfig(encoder="lexical")), constrained=True)
        policy.reset(task)
        policy.act(f"{LAMP_ROOM}\n\nYour task is to: {task}")
        assert policy.task == FLOOR_GOAL  # the first goal rationale's reading (or the templated task itself)
        policy.act(LAMP_DESK)
        assert policy.task == after and reasoner.tasks == [after], task


def test_an_ambiguous_target_is_the_one_the_room_has() -> None:
    from deder_task.goal_grounding import seen_target_goal

    human = "Put a heated mug down on a table."
    goal = "put a hot mug in diningtable"
    assert seen_target_goal(goal, human, {"Mug", "SideTable", "Fridge"}) == "put a hot mug in sidetable"
    assert seen_target_goal("heat some mug and put it in diningtable", human, {"SideTable"}) == (
        "put a hot mug in sidetable")  # in the first form
    assert seen_target_goal(goal, human, {"DiningTable", "SideTable"}) is None  # the goal's table is there
    assert seen_target_goal(goal, human, {"SideTable", "CoffeeTable"}) is None  # two others: no answer
    assert seen_target_goal(goal, "Put a heated mug in the dining table", {"SideTable"}) is None  # named alone
    assert seen_target_goal(goal, goal, {"SideTable"}) is None  # a templated task names its receptacle
    assert seen_target_goal("put a hot mug in fridge", human, {"SideTable"}) is None  # not the words' target


class _TableReasoner:
    def generate_batch(self, tasks, subgraphs):
        self.tasks = list(tasks)
        return [["put a mug in diningtable", "Agent At Room", "none", "pick up mug", "none", "mug", "GotoLocation"]
                for _ in tasks]


def test_the_episode_puts_on_the_table_the_room_has() -> None:
    """ALFWorld's first observation lists the room's receptacles: "a table" read as Φ_R's DiningTable
    becomes the room's SideTable at once, for human words only."""
    room = "You are in the middle of a room. Looking quickly around you, you see a bed 1, and a sidetable 1."
    for task, after in (("Put the mug on a table.", "put a mug in sidetable"),
                        ("put a mug in diningtable", "put a mug in diningtable")):
        reasoner = _TableReasoner()
        policy = DederPolicy(reasoner, _Planner(), deder_kg_factory(KGConfig(encoder="lexical")), constrained=True)
        policy.reset(task)
        policy.act(f"{room}\n\nYour task is to: {task}")
        policy.act("You arrive at loc 3. On the sidetable 1, you see a mug 1.")
        assert policy.task == after and reasoner.tasks == [after], task
