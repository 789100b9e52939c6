"""``deder bag play``: publish a bag's tasks and observations into the graph and compare, step by step,
the plans the stack published with the plans recorded in the bag.

Two pacings: ``lockstep`` sends o_{t+1} only after the stack answered o_t (as fast as the stack goes;
every step gets a plan), ``timed`` keeps the recorded timing (scaled by ``rate``), so a stack slower
than the recording drops stale observations and those steps show no plan.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

from deder_training.ros.bag_io import REFERENCE_PLAN_TOPIC, episodes_from_messages, read_messages
from deder_training.ros.graph import GraphTimeout, StackClient

from deder_msgs_py.topics import OBSERVATION_TOPIC, TASK_TOPIC


@dataclass
class StepReport:
    """One bag step: what was recorded and what the stack answered (None: no answer)."""

    episode: int
    step: int
    observation: str
    recorded_plan: str
    stack_plan: str | None
    latency_ms: float | None
    rationales: tuple[str, ...] = ()

    @property
    def matches(self) -> bool:
        """The stack's plan equals the recorded one."""
        return self.stack_plan is not None and self.stack_plan == self.recorded_plan


def play_lockstep(client: StackClient, path: Path, step_timeout_s: float) -> list[StepReport]:
    """Replay episode by episode, one observation per answered plan."""
    reports: list[StepReport] = []
    for index, episode in enumerate(episodes_from_messages(list(read_messages(path)))):
        kg_episode = client.start_episode(episode.task)
        for step, obs in enumerate(episode.observations):
            sent = client.publish_observation(obs)
            reply = client.wait_reply(kg_episode, step, step_timeout_s)
            recorded = episode.reference_plans[step] if step < len(episode.reference_plans) else ""
            reports.append(StepReport(index, step, obs, recorded, reply.plan, (reply.received - sent) * 1000.0,
                                      reply.rationales))
    return reports


def play_timed(client: StackClient, path: Path, rate: float, tail_timeout_s: float) -> list[StepReport]:
    """Replay with the recorded inter-message timing divided by ``rate``; late answers are collected."""
    if rate <= 0:
        raise ValueError(f"rate: expected > 0, got {rate}")
    messages = [m for m in read_messages(path) if m.topic in (TASK_TOPIC, OBSERVATION_TOPIC, REFERENCE_PLAN_TOPIC)]
    client.wait_diagnostics(lambda d: "kg_node" in d, 10.0)  # learn kg_node's current episode number
    base = client.kg_episode()
    sent: dict[tuple[int, int], float] = {}
    episode, step = -1, -1
    start_wall = time.perf_counter()
    start_bag = messages[0].timestamp_ns if messages else 0
    for msg in messages:
        due = start_wall + (msg.timestamp_ns - start_bag) / 1e9 / rate
        time.sleep(max(0.0, due - time.perf_counter()))  # pacing to the recording, not a discovery wait
        if msg.topic == TASK_TOPIC:
            client.publish_task(msg.text)
            episode, step = episode + 1, -1
        elif msg.topic == OBSERVATION_TOPIC and episode >= 0:
            step += 1
            sent[(episode, step)] = client.publish_observation(msg.text)
    last = max(sent, default=None)
    if last is not None:
        try:
            client.wait_reply(base + 1 + last[0], last[1], tail_timeout_s)
        except GraphTimeout:
            pass  # the last step may have been superseded; the report shows it unanswered
    answers = {(r.episode - base - 1, r.step): r for r in client.replies}
    reports = []
    for index, ep in enumerate(episodes_from_messages(messages)):
        for s, obs in enumerate(ep.observations):
            reply = answers.get((index, s))
            recorded = ep.reference_plans[s] if s < len(ep.reference_plans) else ""
            latency = (reply.received - sent[(index, s)]) * 1000.0 if reply else None
            reports.append(StepReport(index, s, obs, recorded, reply.plan if reply else None, latency,
                                      reply.rationales if reply else ()))
    return reports


def play_bag(path: Path | str, mode: str = "lockstep", rate: float = 1.0, step_timeout_s: float = 60.0,
             stack_timeout_s: float = 60.0) -> list[StepReport]:
    """Replay ``path`` into the running stack and return one report per recorded step."""
    if mode not in ("lockstep", "timed"):
        raise ValueError(f"mode: expected 'lockstep' or 'timed', got {mode!r}")
    client = StackClient("deder_bag_player")
    try:
        client.wait_for_stack(stack_timeout_s)
        if mode == "lockstep":
            return play_lockstep(client, Path(path), step_timeout_s)
        return play_timed(client, Path(path), rate, step_timeout_s)
    finally:
        client.close()


def format_report(reports: list[StepReport]) -> str:
    """A step-by-step table plus a one-line summary."""
    lines = [f"{'ep':>3} {'step':>4}  {'match':5}  {'recorded':32}  stack"]
    for r in reports:
        mark = "n/a" if not r.recorded_plan else "yes" if r.matches else ("-" if r.stack_plan is None else "no")
        recorded = r.recorded_plan or "(none recorded)"
        lines.append(f"{r.episode:>3} {r.step:>4}  {mark:5}  {recorded[:32]:32}  {r.stack_plan or '(none)'}")
    answered = sum(r.stack_plan is not None for r in reports)
    referenced = [r for r in reports if r.recorded_plan]
    if not referenced:
        lines.append(f"{len(reports)} steps, {answered} answered; the bag records no reference plans, so there "
                     "is nothing to compare the stack's plans with")
    else:
        matched = sum(r.matches for r in referenced)
        lines.append(f"{len(reports)} steps, {answered} answered, {matched} of {len(referenced)} recorded plans matched")
    return "\n".join(lines)


def report_json(reports: list[StepReport]) -> list[dict]:
    """Reports as plain dicts (for --out)."""
    return [asdict(r) | {"matches": r.matches} for r in reports]
