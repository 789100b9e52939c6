"""The KG stage of one planning step, U then V, as one object: the in-process policy, KgNode and the
training pipeline all call this, so the subgraph a model is trained on is the one it sees at run time."""

from __future__ import annotations

from deder_msgs_py.prompts import format_subgraph
from deder_task.goal_grounding import seen_lamp_goal, seen_target_goal

from deder_kg_node.affordance import affordable_plans
from deder_kg_node.graph import AGENT, EmbodiedKG, KGConfig, Triple
from deder_kg_node.names import type_of
from deder_kg_node.parsing import parse_observation
from deder_kg_node.retrieval import retrieve_with_config
from deder_kg_node.search_memory import looked_into, needless_revisits, task_types
from deder_kg_node.update import apply_events, set_task


class EpisodeKG:
    """g_t for one episode: ``reset(h)`` starts it, ``observe(o_t, a_{t-1})`` returns V(o_t, h; U(...))."""

    def __init__(self, config: KGConfig | None = None, search_memory: bool = True, seen_goal: bool = True) -> None:
        self.config = config or KGConfig()
        self.search_memory = search_memory  # False: the guard leaves out needless revisits (tests of its other rules)
        self.seen_goal = seen_goal  # False: no lamp or receptacle of the goal taken from the room (the rule seen_goal)
        self.kg = EmbodiedKG(self.config.max_triples)
        self.task = ""
        self.instruction = ""  # the task the episode began with (``reset``); ``retask`` keeps it
        self.futile: set[str] = set()
        self._last_observation: str | None = None
        self._situation: tuple | None = None  # (o_t, what the agent holds): where a_t is issued
        self._tried: dict[tuple, set[str]] = {}  # situation -> plans issued in it this episode
        self._history: list[str] = []  # "a_{t-1} -> o_t" per step, for KGConfig.reasoner_input == "history"
        self._undo: str | None = None  # the plan that would undo the last pickup or put (:func:`undoing`)
        self._explored: set[str] = set()  # receptacle instances looked into (``search_memory``)
        self._named: frozenset[str] = frozenset()  # the types the task makes worth going back for
        # The learned goal reader's reading of the instruction (goal_reader.EpisodeReading; None: the word
        # rules' seen_lamp_goal / seen_target_goal settle the goal on the room instead). Set after reset.
        self.goal_reading = None

    def reset(self, task: str) -> None:
        """Start a new episode for task description ``task``."""
        self.kg.reset()
        self.futile, self._last_observation = set(), None
        self._situation, self._tried, self._history, self._undo = None, {}, [], None
        self._explored = set()
        self.instruction = task
        self.retask(task)

    def retask(self, task: str) -> None:
        """Go on with the episode under the task description ``task`` (the graph is kept)."""
        self.task, self._named = task, task_types(task)
        set_task(self.kg, task)

    def observe(self, observation: str, last_action: str | None) -> list[Triple]:
        """Apply U(g_{t-1}, a_{t-1}, o_t) and return the retrieved subgraph g (deterministic order).

        Also sets :attr:`futile`, the plans the planner's no-progress guard avoids now: a_{t-1} when it
        changed nothing (``Nothing happens.``, or o_t repeats o_{t-1} word for word), and every plan
        issued earlier in the episode in this same situation (o_t word for word, holding the same
        objects in the same states; after a plan that changed nothing, the situation it was issued in):
        the episode came back here after it, so issuing it again closes a cycle (``GotoLocation
        ArmChair`` grounded to armchair 1, 2, 1, ... until the step cap). And the plan that would undo
        a_{t-1} when a_{t-1} worked (:func:`undoing`): putting an object back where it was just picked
        up returns the world to the state before, a cycle the observation text does not show. A heat,
        cool or clean of the held object in place keeps that undo: putting the heated apple back into
        the microwave it was taken from is the same cycle, with the next search for an apple after it.
        And every ``GotoLocation`` that can only go back to receptacles already looked into for nothing the
        task names (``deder_kg_node.search_memory``).
        """
        events = parse_observation(observation)
        text = observation.strip()
        unchanged = text == self._last_observation or any(e.kind == "failed" for e in events)
        action = last_action.strip() if last_action else ""
        if action and self._situation is not None:
            self._tried.setdefault(self._situation, set()).add(action)
        self._last_observation = text
        self._history.append(f"{action} -> {text}" if action else text)
        apply_events(self.kg, last_action, events)
        # A look goal read from words that leave its lamp open ("the lamp") takes the lamp this room has
        # (deder_task.goal_grounding.seen_lamp_goal; not in the paper): callers read the task back.
        # So does a goal whose receptacle the words name ambiguously ("the table": seen_target_goal).
        # With the learned reader its doubtful slots are settled on the room instead (goal_reader.settle).
        seen = {type_of(n) for n in self.entities()}
        if self.goal_reading is not None:
            goal = self.goal_reading.observe(seen) if self.seen_goal else None
            if goal is not None:
                self.retask(goal)
        for seen_goal in (seen_lamp_goal, seen_target_goal) if self.seen_goal and self.goal_reading is None else ():
            goal = seen_goal(self.task, self.instruction, seen)
            if goal is not None:
                self.retask(goal)
        if self.task:
            set_task(self.kg, self.task)  # an observation that restates the task reset the graph
        if not unchanged or self._situation is None:  # "Nothing happens." names no situation: it is the last one
            self._situation = (text, self._holding())
        self.futile = ({action} if action and unchanged else set()) | self._tried.get(self._situation, set())
        self._undo = (undoing(action) or kept_undo(self._undo, action)) if action and not unchanged else None
        if self._undo:
            self.futile.add(self._undo)
        self._explored |= looked_into(self.kg.triples())
        if self.search_memory:
            self.futile |= self.needless_revisits()
        return retrieve_with_config(self.kg, observation, self.task, self.config)

    def needless_revisits(self) -> set[str]:
        """The ``GotoLocation`` plans that can only go back to receptacles looked into earlier for nothing
        the task names (``deder_kg_node.search_memory``); part of :attr:`futile`."""
        return needless_revisits(self.kg.triples(), self._explored, self._named)

    def _holding(self) -> frozenset[Triple]:
        """What the agent holds and the held objects' own facts (states such as ``Apple Is Hot``)."""
        held = set(self.kg.objects(AGENT, "Holding"))
        return frozenset(t for t in self.kg.triples() if t[0] in held or (t[0] == AGENT and t[1] == "Holding"))

    def entities(self) -> set[str]:
        """Every entity name in the whole KG g_t (subjects and objects of all its triples): the objects
        present in the KG, which constrained decoding lets a plan name. Names are at the retriever's
        level (``type``: ``Drawer`` for ``Drawer 2``); the task description is not a name."""
        rename = type_of if self.config.level == "type" else str
        return {rename(n) for s, r, o in self.kg.triples() if r != "Task" for n in (s, o)}

    def affordable_plans(self, entities: set[str] | None = None) -> list[str]:
        """The grammatical plans over :meth:`entities` (or ``entities``, when the caller has them) that the
        KG says can succeed now (``End`` always): what constrained decoding lets Φ_P write
        (``deder_kg_node.affordance``)."""
        return affordable_plans(self.entities() if entities is None else entities, self.kg.triples())

    def observe_text(self, observation: str, last_action: str | None) -> str:
        """U, then Φ_R's input text of this step: :meth:`observe` formatted
        (``deder_msgs_py.prompts.format_subgraph``), or with ``reasoner_input="history"`` the raw history."""
        triples = self.observe(observation, last_action)
        return self.history_text() if self.config.reasoner_input == "history" else format_subgraph(triples)

    def history_text(self) -> str:
        """The last ``history_steps`` steps as ``a_{t-1} -> o_t``, newest first (what a truncated encoder
        input keeps is the present): the "− KG" ablation's input in place of the subgraph."""
        return " || ".join(reversed(self._history[-self.config.history_steps:]))


#: Plans that change the held object's state where the agent stands (it neither moves nor lets go).
IN_PLACE_STATE_PLANS = ("HeatObject", "CoolObject", "CleanObject")


def kept_undo(undo: str | None, plan: str) -> str | None:
    """``undo`` still undoes the last pickup after ``plan`` worked when ``plan`` heated, cooled or cleaned
    the object that pickup took (``PutObject Apple Microwave`` after ``PickupObject Apple Microwave``,
    ``HeatObject Apple Microwave``); None otherwise."""
    verb, *args = plan.split()
    if undo is None or verb not in IN_PLACE_STATE_PLANS or not args:
        return None
    undo_verb, *undo_args = undo.split()
    return undo if undo_verb == "PutObject" and undo_args[:1] == args[:1] else None


def undoing(plan: str) -> str | None:
    """The plan that undoes ``plan`` right after it worked, at the plans' type level: ``PutObject X R``
    after ``PickupObject X R`` (the agent has not moved, so R is the receptacle it took X from) and
    ``PickupObject X R`` after ``PutObject X R``; None for any other plan."""
    verb, *args = plan.split()
    if len(args) != 2:
        return None
    inverse = {"PickupObject": "PutObject", "PutObject": "PickupObject"}.get(verb)
    return f"{inverse} {args[0]} {args[1]}" if inverse else None
