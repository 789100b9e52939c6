"""``admissible_commands()`` is exactly the set of commands ``step`` accepts, along random walks."""

from __future__ import annotations

import copy
import random

from sim_helpers import KITCHEN, O, make_task

from deder_training.sim.env import AlfredEnv

VERBS = ("go to {a}", "take {a} from {b}", "put {a} in/on {b}", "open {a}", "close {a}", "use {a}",
         "heat {a} with {b}", "cool {a} with {b}", "clean {a} with {b}", "slice {a} with {b}", "examine {a}")


def clone(env: AlfredEnv) -> AlfredEnv:
    """A deep copy sharing the (read-only) catalog and task."""
    return copy.deepcopy(env, {id(env.catalog): env.catalog, id(env.task): env.task})


def accepted_commands(env: AlfredEnv, rng: random.Random, samples: int) -> tuple[set[str], set[str]]:
    """(sampled commands that step accepts, the sampled commands) on copies of ``env``."""
    names = sorted(env.state.by_name)
    tried, ok = set(), set()
    for _ in range(samples):
        command = rng.choice(VERBS).format(a=rng.choice(names), b=rng.choice(names))
        tried.add(command)
        probe = clone(env)
        if probe.step(command).accepted:
            ok.add(command)
    return ok, tried


def test_admissible_matches_step_on_random_walks():
    rng = random.Random(0)
    objects = (*KITCHEN, O("Lettuce_1", "Lettuce", "CounterTop_2"))
    for task_type, obj, parent in (("pick_heat_then_place_in_recep", "Potato", "DiningTable"),
                                   ("pick_and_place_with_movable_recep", "Lettuce", "DiningTable")):
        task = make_task(task_type, obj, parent, mrecep="Bowl" if "movable" in task_type else "", objects=objects)
        env = AlfredEnv(task, max_steps=400)
        env.reset()
        for _ in range(12):
            admissible = set(env.admissible_commands())
            for command in admissible:
                assert clone(env).step(command).accepted, command
            ok, tried = accepted_commands(env, rng, 40)
            assert ok <= admissible, ok - admissible
            env.step(rng.choice(sorted(admissible - {"look", "inventory"})))
            if env.done:
                break
