"""Whatever text a policy sends, ``step`` answers with a StepResult and never raises."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
from sim_helpers import make_task

from deder_training.sim.env import AlfredEnv

WORDS = st.sampled_from(["GotoLocation", "PickupObject", "PutObject", "OpenObject", "HeatObject", "SliceObject",
                         "ToggleObject", "End", "go", "to", "take", "from", "put", "in/on", "apple", "1", "2",
                         "countertop", "Fridge", "Sink", "knife", "use", "with", "", "Ünïcode", "\t"])


@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.lists(st.one_of(st.text(max_size=30), st.lists(WORDS, max_size=5).map(" ".join)), max_size=12))
def test_random_commands_never_raise(commands):
    env = AlfredEnv(make_task("pick_and_place_simple", "Apple", "Fridge"), max_steps=10)
    env.reset()
    for command in commands:
        r = env.step(command)
        assert isinstance(r.observation, str) and r.observation
        assert r.accepted or (r.observation == "Nothing happens." and r.reason)
        assert r.goal_conditions[1] == 1
    assert env.steps <= 10


def test_non_text_commands_are_rejected():
    env = AlfredEnv(make_task("pick_and_place_simple", "Apple", "Fridge"))
    env.reset()
    for bad in (None, 42, "   "):
        r = env.step(bad)  # type: ignore[arg-type]
        assert not r.accepted and "empty or non-text" in r.reason
