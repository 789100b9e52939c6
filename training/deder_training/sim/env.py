"""``AlfredEnv``: one episode of the symbolic ALFRED world with ALFWorld-style text (docs/CONTRACTS.md).

``step`` accepts a Table A.6 plan (``PickupObject Apple CounterTop``, grounded by
:mod:`~deder_training.sim.plan_executor`: the ``agent`` executor by default, ``oracle`` on request) or an ALFWorld instance command (``take apple 1 from
countertop 1``). Nothing a caller sends raises: a bad plan, an unknown name or a failed precondition gives
``accepted=False``, the observation ``Nothing happens.`` and a ``reason``. Every call counts against
``max_steps``; ``End`` (or ALFRED's ``NoOp``) ends the episode.
"""

from __future__ import annotations

from dataclasses import dataclass

from deder_msgs_py.serving import DEFAULT_MAX_STEPS, EXECUTORS

from deder_training.sim import observations as obs
from deder_training.sim.agent_executor import AgentExecutor
from deder_training.sim.commands import admissible_commands, run_command
from deder_training.sim.goals import goal_conditions
from deder_training.sim.plan_executor import PLAN_ARITY, OracleExecutor, PlanError, PlanExecutor, plan_action
from deder_training.sim.scenes import SceneCatalog, default_catalog
from deder_training.sim.task import Goal, Task
from deder_training.sim.world import World, build_world


@dataclass(frozen=True)
class StepResult:
    """What one ``step`` returns."""

    observation: str
    won: bool
    done: bool  # won, End, or the step limit reached
    goal_conditions: tuple[int, int]  # (met, total)
    accepted: bool
    reason: str = ""  # why a command was not accepted ("" when accepted)
    command: str = ""  # the instance command actually executed ("" if none)


class AlfredEnv:
    """A text environment over one :class:`Task`."""

    def __init__(self, task: Task, max_steps: int = DEFAULT_MAX_STEPS, catalog: SceneCatalog | None = None,
                 executor: str = "agent") -> None:
        if max_steps < 1:
            raise ValueError(f"max_steps: expected a positive step limit, got {max_steps}")
        self.task = task
        self.max_steps = max_steps
        self.catalog = catalog or default_catalog()
        self.executor_kind = executor
        self.state: World = build_world(task, self.catalog)
        self._executor = self._new_executor()
        self.steps = 0
        self.won = False
        self.done = False

    def reset(self) -> str:
        """Start (or restart) the episode; returns the room description and the task."""
        self.state = build_world(self.task, self.catalog)
        self._executor = self._new_executor()
        self.steps, self.won, self.done = 0, False, False
        return f"{obs.describe_room(self.state)}\n\nYour task is to: {self.task.description}"

    def _new_executor(self) -> PlanExecutor:
        executor = make_executor(self.executor_kind, self.state, self.task.goal, self.catalog)
        if self.executor_kind == "agent":
            executor.hold(self.task.description)  # what the agent is told, read as a goal template
        return executor

    def hold_goal(self, goal) -> None:
        """The goal the agent holds now (a goal-template text or a Goal; the policy's, after it read the
        instruction): the agent executor grounds with it. The oracle keeps the true goal."""
        if self.executor_kind == "agent":
            self._executor.hold(goal)

    def goal_conditions(self) -> tuple[int, int]:
        """(met, total) goal conditions now."""
        return goal_conditions(self.state, self.task.goal)

    def _result(self, text: str, accepted: bool, reason: str = "", command: str = "") -> StepResult:
        met, total = self.goal_conditions()
        self.won = self.won or met == total
        self.done = self.done or self.won or self.steps >= self.max_steps
        return StepResult(text, self.won, self.done, (met, total), accepted, reason, command)

    def step(self, command: str) -> StepResult:
        """Apply one plan or instance command."""
        if self.done:
            return StepResult(obs.NOTHING_HAPPENS, self.won, True, self.goal_conditions(), False,
                              "the episode is over; call reset()")
        self.steps += 1
        if not isinstance(command, str) or not command.strip():
            return self._result(obs.NOTHING_HAPPENS, False, f"empty or non-text command: {command!r}")
        action = plan_action(command)
        if action in ("End", "NoOp"):
            if len(command.split()) > 1:
                return self._result(obs.NOTHING_HAPPENS, False, f"{action} takes no arguments: {command!r}")
            self.done = True
            return self._result("You end the episode.", True, "", action)
        if action is not None:
            try:
                command = self._executor.ground(command)
            except PlanError as err:
                return self._result(obs.NOTHING_HAPPENS, False, str(err))
        outcome = run_command(self.state, command, self.catalog)
        if outcome.ok:
            self._executor.executed(command)
        return self._result(outcome.text, outcome.ok, outcome.reason, command if outcome.ok else "")

    def admissible_commands(self) -> list[str]:
        """Instance commands whose preconditions hold now."""
        return admissible_commands(self.state, self.catalog)

    def admissible_plans(self) -> list[str]:
        """Type-level plans (Table A.6) whose grounding succeeds and whose command is admissible now."""
        ents = self.state.entities
        allowed = set(self.admissible_commands())
        candidates = {f"GotoLocation {ents[r].type}" for r in self.state.receptacles}
        for cmd in allowed:
            words = cmd.split()
            names = [n for n in (" ".join(words[i:i + 2]) for i in range(len(words))) if n in self.state.by_name]
            types = [ents[self.state.by_name[n]].type for n in names]
            verb = words[0]
            if verb == "take" and len(types) == 2:
                candidates.add(f"PickupObject {types[0]} {types[1]}")
            elif verb == "put" and len(types) == 2:
                candidates.add(f"PutObject {types[0]} {types[1]}")
            elif verb in ("open", "close") and types:
                candidates.add(f"{'OpenObject' if verb == 'open' else 'CloseObject'} {types[0]}")
            elif verb == "use" and types:
                candidates.add(f"ToggleObject {types[0]}")
            elif verb == "slice" and types:
                candidates.add(f"SliceObject {types[0]}")
            elif verb in ("heat", "cool", "clean") and len(types) == 2:
                candidates.add(f"{verb.capitalize()}Object {types[0]} {types[1]}")
        plans = []
        for plan in sorted(candidates):
            try:
                if plan.startswith("GotoLocation") or self._executor.ground(plan) in allowed:
                    plans.append(plan)
            except PlanError:
                continue
        return plans + ["End"]


__all__ = ["AlfredEnv", "StepResult", "PLAN_ARITY"]


def make_executor(kind: str, world: World, goal: Goal, catalog: SceneCatalog) -> PlanExecutor:
    """The executor of ``kind`` (deder_msgs_py.serving.EXECUTORS) for an episode whose true goal is ``goal``: the oracle
    keeps it, the agent starts from the task description's goal (AlfredEnv passes it) and never sees it."""
    if kind == "oracle":
        return OracleExecutor(world, goal, catalog)
    if kind == "agent":
        return AgentExecutor(world, catalog)
    raise ValueError(f"executor: expected one of {list(EXECUTORS)}, got {kind!r}")
