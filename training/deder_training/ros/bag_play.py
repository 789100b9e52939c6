"""``deder bag play``: publish a bag's tasks and observations into the graph and compare, step by step,
the plans the stack published with the plans recorded in the bag (``/deder/reference_plan`` of a simulator
bag, else the recorded stack's ``/deder/plan_info`` or ``/deder/plan``; see ``bag_io.read_bag``). With
``record``, the stack's answers are recorded meanwhile into a new bag (``graph_recorder``).

Two pacings: ``lockstep`` sends o_{t+1} only after the stack answered o_t (as fast as the stack goes;
every step gets a plan), ``timed`` keeps the recorded timing (scaled by ``rate``), so a stack slower
than the recording drops stale observations and those steps show no plan.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

from deder_msgs_py.topics import KG_TOPIC, OBSERVATION_TOPIC, PLAN_INFO_TOPIC, PLAN_TOPIC, RATIONALES_TOPIC, TASK_TOPIC

from deder_training.ros.bag_io import BagPayload, read_bag, read_payloads
from deder_training.ros.graph_client import GraphTimeout, StackClient, wait_until
from deder_training.ros.graph_recorder import GraphRecorder

DRAIN_TIMEOUT_S = 10.0  # after the replay, how long the recorder may take to receive the last answers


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
    stack_episode: int | None = None  # kg_node's episode number of the answer (None: no answer)

    @property
    def matches(self) -> bool:
        """The stack's plan equals the recorded one."""
        return self.stack_plan is not None and self.stack_plan == self.recorded_plan


def play_lockstep(client: StackClient, path: Path, step_timeout_s: float) -> list[StepReport]:
    """Replay episode by episode, one observation per answered plan."""
    reports: list[StepReport] = []
    for index, episode in enumerate(read_bag(path)):
        kg_episode = client.start_episode(episode.task)
        for step, obs in enumerate(episode.observations):
            sent = client.publish_observation(obs)
            reply = client.wait_reply(kg_episode, step, step_timeout_s)
            recorded = episode.reference_plans[step] if step < len(episode.reference_plans) else ""
            reports.append(StepReport(index, step, obs, recorded, reply.plan, (reply.received - sent) * 1000.0,
                                      reply.rationales, kg_episode))
    return reports


def play_timed(client: StackClient, path: Path, rate: float, tail_timeout_s: float) -> list[StepReport]:
    """Replay with the recorded inter-message timing divided by ``rate``; late answers are collected."""
    if rate <= 0:
        raise ValueError(f"rate: expected > 0, got {rate}")
    payloads = read_payloads(path, topics=(TASK_TOPIC, OBSERVATION_TOPIC))
    messages: list[BagPayload] = sorted(payloads.get(TASK_TOPIC, []) + payloads.get(OBSERVATION_TOPIC, []),
                                        key=lambda m: m.timestamp_ns)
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
            client.publish_task(msg.value)
            episode, step = episode + 1, -1
        elif msg.topic == OBSERVATION_TOPIC and episode >= 0:
            step += 1
            sent[(episode, step)] = client.publish_observation(msg.value)
    last = max(sent, default=None)
    if last is not None:
        try:
            client.wait_reply(base + 1 + last[0], last[1], tail_timeout_s)
        except GraphTimeout:
            pass  # the last step may have been superseded; the report shows it unanswered
    answers = {(r.episode - base - 1, r.step): r for r in client.replies}
    reports = []
    for index, ep in enumerate(read_bag(path)):
        for s, obs in enumerate(ep.observations):
            reply = answers.get((index, s))
            recorded = ep.reference_plans[s] if s < len(ep.reference_plans) else ""
            latency = (reply.received - sent[(index, s)]) * 1000.0 if reply else None
            reports.append(StepReport(index, s, obs, recorded, reply.plan if reply else None, latency,
                                      reply.rationales if reply else (), reply.episode if reply else None))
    return reports


def play_bag(path: Path | str, mode: str = "lockstep", rate: float = 1.0, step_timeout_s: float = 60.0,
             stack_timeout_s: float = 60.0, record: Path | str | None = None,
             domain_id: int | None = None) -> list[StepReport]:
    """Replay ``path`` into the running stack and return one report per recorded step.

    ``record``: also record the graph's traffic during the replay (tasks, observations, the typed
    ``/deder/kg``, ``/deder/rationales``, ``/deder/plan_info`` and ``/deder/plan``) into this new bag.

    Raises:
        GraphTimeout: the stack (or, with ``record``, a topic's publisher) did not appear, or a plan was late.
        BagError, PayloadError: the bag cannot be read (see ``bag_io.read_payloads``).
    """
    if mode not in ("lockstep", "timed"):
        raise ValueError(f"mode: expected 'lockstep' or 'timed', got {mode!r}")
    read_bag(path)  # a bag that cannot be read fails before anything is published or recorded
    client = StackClient("deder_bag_player", domain_id=domain_id)
    recorder = None
    try:
        client.wait_for_stack(stack_timeout_s)
        if record is not None:
            recorder = _start_recorder(client, Path(record), Path(path), domain_id, stack_timeout_s)
        if mode == "lockstep":
            reports = play_lockstep(client, Path(path), step_timeout_s)
        else:
            reports = play_timed(client, Path(path), rate, step_timeout_s)
        if recorder is not None:
            # Every plan the client got has its KG, rationales, plan and plan_info on the wire already.
            answered = len(client.replies)
            expected = {topic: answered for topic in (KG_TOPIC, RATIONALES_TOPIC, PLAN_TOPIC, PLAN_INFO_TOPIC)}
            if not recorder.wait_for_counts(expected, DRAIN_TIMEOUT_S):
                raise GraphTimeout(f"the recorder got {recorder.counts} within {DRAIN_TIMEOUT_S:.0f} s of the "
                                   f"replay's end; expected at least {answered} on each stack topic")
        return reports
    finally:
        if recorder is not None:
            recorder.close()
        client.close()


def _start_recorder(client: StackClient, out: Path, source: Path, domain_id: int | None,
                    timeout_s: float) -> GraphRecorder:
    """A ``GraphRecorder`` on ``out`` whose subscriptions have matched the stack and the client."""
    readers = client.obs_pub.get_subscription_count()
    recorder = GraphRecorder(out, domain_id=domain_id, custom={"deder/recorded_from": f"deder bag play {source}"})
    try:
        # /deder/task: the client's publisher (timed) and kg_node's announcements (lockstep).
        recorder.wait_for_publishers(timeout_s, minimum={TASK_TOPIC: 2})
        wait_until(lambda: client.obs_pub.get_subscription_count() > readers, timeout_s,
                   f"the recorder's {OBSERVATION_TOPIC} subscription to match the player")
    except BaseException:
        recorder.close()
        raise
    return recorder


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
