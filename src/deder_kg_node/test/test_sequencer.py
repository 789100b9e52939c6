"""kg_node's step sequencer without ROS: numbering, a_{t-1} before o_t, leftovers, timeouts, ended episodes."""

from __future__ import annotations

from deder_kg_node.sequencer import StepSequencer


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def sequencer(**params) -> tuple[StepSequencer, Clock]:
    clock = Clock()
    return StepSequencer({"max_pending": 4, "plan_timeout_s": 1.0} | params, clock), clock


def test_observations_before_the_first_task_join_it_and_later_leftovers_are_stale() -> None:
    seq, _ = sequencer()
    assert seq.add_observation("o0", 1.0) == [] and seq.next_ready() is None  # no episode yet
    assert seq.begin() == []
    obs, last = seq.next_ready()
    assert (obs.episode, obs.step, obs.text, obs.stamp, last) == (0, 0, "o0", 1.0, None)
    seq.published(0)
    seq.add_observation("o1", 2.0)
    assert [d.kind for d in seq.begin()] == ["stale"]  # o1 of episode 0 never served
    assert seq.episode == 1 and seq.next_ready() is None


def test_step_t_waits_for_plan_t_minus_1_or_the_timeout() -> None:
    seq, clock = sequencer()
    seq.begin()
    seq.add_observation("o0", 0.0)
    seq.published(seq.next_ready()[0].step)
    seq.add_observation("o1", 0.0)
    assert seq.next_ready() is None  # a_0 not known yet
    assert seq.add_plan(0, 0, "GotoLocation Desk") == []
    obs, last = seq.next_ready()
    assert (obs.step, last) == (1, "GotoLocation Desk")
    seq.published(1)
    seq.add_observation("o2", 0.0)
    clock.now = 0.5
    assert seq.check_timeout() == [] and seq.next_ready() is None
    clock.now = 1.5
    assert [d.kind for d in seq.check_timeout()] == ["plan_timeout"]
    obs, last = seq.next_ready()
    assert (obs.step, last) == (2, None)  # served without a_1
    assert [d.kind for d in seq.add_plan(7, 0, "End")] == ["stale_plan"]  # another episode's plan


def test_a_full_queue_drops_the_oldest_and_an_ended_episode_refuses_observations() -> None:
    params = {"max_pending": 2, "plan_timeout_s": 1.0}
    seq = StepSequencer(params)
    seq.begin()
    seq.add_observation("o0", 0.0)
    seq.add_observation("o1", 0.0)
    assert [d.kind for d in seq.add_observation("o2", 0.0)] == ["overflow"]
    params["max_pending"] = 8  # the live parameter dict applies at once
    assert seq.add_observation("o3", 0.0) == []
    assert [o.text for o in seq.queue] == ["o1", "o2", "o3"]
    seq.next_ready()
    assert seq.newer_waiting()
    assert [d.kind for d in seq.end("canceled")] == ["episode_ended"] * 2 and seq.end("again") == []
    assert [d.kind for d in seq.add_observation("o4", 0.0)] == ["episode_ended"]
    seq.begin()
    assert seq.add_observation("o5", 0.0) == [] and seq.next_ready()[0].step == 0
