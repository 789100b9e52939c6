"""ROS stack benchmark: end-to-end latency from observation publish to /deder/plan_info receipt against the
same policy called in-process, the throughput when observations arrive faster than the stack can plan,
and the resident memory of the running stack (three processes, and the single-process bring-up).

Usage: ``python benchmarks/bench_ros.py [--checkpoint DIR] [--steps 30] [--json out.json]``.
Without --checkpoint it builds tiny random models (scrambled so they decode their full budget: the
rationale length is that of trained models, plans are capped at 8 tokens as real plans are 1-4 words).
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

import psutil
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "ros"))  # the graph-test harness builds the tiny checkpoint


def percentile(values: list[float], q: float) -> float:
    """The q-th percentile (nearest rank) of ``values``."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q / 100 * len(ordered)) - 1))]


def observations(n_steps: int, seed: int) -> list[tuple[str, list[str]]]:
    """(task, observations) of expert episodes, about ``n_steps`` observations in all."""
    from deder_training.ros.bag_record import expert_policy, rollout
    from deder_training.sim.procgen import generate_tasks

    out, total = [], 0
    for task in generate_tasks(max(1, n_steps // 4), seed):
        episode = rollout(expert_policy(task), task, max_steps=12)
        out.append((episode.task, episode.observations))
        total += len(episode.observations)
        if total >= n_steps:
            break
    return out


STAGES = ("kg", "reasoner", "planner")


def in_process(checkpoint: Path, episodes: list) -> tuple[list[float], dict[str, list[float]]]:
    """Per-step milliseconds of DederPolicy.act on the same observations, in all and per stage."""
    from deder_training.evaluation.policy_dir import load_policy

    policy = load_policy(checkpoint)
    times, stages = [], {k: [] for k in STAGES}
    for task, obs_list in episodes:
        policy.reset(task)
        for obs in obs_list:
            start = time.perf_counter()
            policy.act(obs)
            times.append((time.perf_counter() - start) * 1000.0)
            for k in STAGES:
                stages[k].append(policy.last_step.latency[k] * 1000.0)
    return times, stages


def stack_rss_mb(procs: dict) -> dict[str, float]:
    """Resident memory (MiB) of each running child of a Bringup and its own children."""
    out = {}
    for name, popen in procs.items():
        proc = psutil.Process(popen.pid)
        out[name] = sum(p.memory_info().rss for p in [proc, *proc.children(recursive=True)]) / 2**20
    return out


def through_stack(checkpoint: Path, episodes: list, single: bool, flood_hz: float, flood_s: float) -> dict:
    """Lockstep latency, flood throughput and RSS of one bring-up."""
    from deder_training.ros.bringup import Bringup, stack_overrides
    from deder_training.ros.graph_client import StackClient, ros_env

    domain = random.randint(101, 232)
    with Bringup(overrides=stack_overrides(checkpoint), single_process=single, env=ros_env(domain)) as up:
        client = StackClient("bench_client", domain_id=domain)
        try:
            client.wait_for_stack(120.0)
            e2e, overhead, waits, stages = [], [], [], {k: [] for k in STAGES}
            for task, obs_list in episodes:
                ep = client.start_episode(task)
                for step, obs in enumerate(obs_list):
                    sent = client.publish_observation(obs)
                    reply = client.wait_reply(ep, step, 60.0)
                    e2e.append((reply.received - sent) * 1000.0)
                    inside = sum(v for k, v in reply.latencies_ms.items() if not k.startswith("wait_"))
                    overhead.append(e2e[-1] - inside)  # everything but the time spent inside U/V, Φ_R, Φ_P
                    waits.append({k: v for k, v in reply.latencies_ms.items() if k.startswith("wait_")})
                    for k in STAGES:
                        stages[k].append(reply.latencies_ms.get(k, 0.0))
            rss = stack_rss_mb(up.procs)
            # Flood: one episode's observations (cycled) at ``flood_hz``, far faster than the stack plans;
            # kg_node folds the backlog into the graph and plans only the newest observation.
            task, obs_list = episodes[0]
            ep = client.start_episode(task)
            before = len(client.replies)
            start = time.perf_counter()
            sent = 0
            while time.perf_counter() - start < flood_s:
                client.publish_observation(obs_list[sent % len(obs_list)])
                sent += 1
                time.sleep(max(0.0, start + sent / flood_hz - time.perf_counter()))  # pacing the flood
            elapsed = time.perf_counter() - start
            served = len([r for r in client.replies[before:] if r.episode == ep])
        finally:
            client.close()
    return {"e2e_ms": e2e, "transport_ms": overhead, "waits_ms": waits, "stages_ms": stages, "rss_mb": rss,
            "flood_sent": sent,
            "flood_served": served, "flood_s": elapsed}


ECHO_NODE = """
import rclpy
from deder_ros_common.executor import handoff_executor
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("bench_echo")
pub = node.create_publisher(String, "/bench/pong", 10)
node.create_subscription(String, "/bench/ping", lambda m: pub.publish(m), 10)
executor = handoff_executor(4)
executor.add_node(node)
try:
    executor.spin()
except BaseException:
    pass
"""


def rclpy_round_trip_ms(n: int = 100) -> list[float]:
    """The floor: round trips to an echo node in another process (one hop each way, same executor type)."""
    import subprocess
    import threading

    from std_msgs.msg import String

    from deder_training.ros.graph_client import StackClient, ros_env, wait_until

    domain = random.randint(101, 232)
    echo = subprocess.Popen([sys.executable, "-c", ECHO_NODE], env=ros_env(domain))
    client = StackClient("bench_ping", domain_id=domain)
    got = threading.Event()
    client.node.create_subscription(String, "/bench/pong", lambda m: got.set(), 10)
    ping = client.node.create_publisher(String, "/bench/ping", 10)
    try:
        wait_until(lambda: ping.get_subscription_count() > 0 and client.node.count_publishers("/bench/pong") > 0,
                   60.0, "the echo node")
        times = []
        for i in range(n + 5):
            got.clear()
            start = time.perf_counter()
            ping.publish(String(data="x" * 800))  # about the size of a KG or rationale payload
            if not got.wait(5.0):
                continue
            if i >= 5:  # the first few include discovery settling
                times.append((time.perf_counter() - start) * 1000.0)
        return times
    finally:
        client.close()
        echo.terminate()
        echo.wait()


def main() -> int:
    """Run the benchmark and print a short report."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", type=Path, help="a trained policy (default: tiny random models)")
    parser.add_argument("--steps", type=int, default=30, help="lockstep steps to time (default 30)")
    parser.add_argument("--flood-hz", type=float, default=50.0, help="observation rate of the flood (default 50)")
    parser.add_argument("--flood-seconds", type=float, default=5.0, help="flood duration (default 5)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--encoder", choices=("lexical", "minilm"), default="lexical",
                        help="KG relevance encoder of the built tiny policy (minilm loads torch in kg_node too)")
    parser.add_argument("--json", type=Path, help="also write the numbers here")
    args = parser.parse_args()
    torch.set_num_threads(1)
    checkpoint = args.checkpoint
    if checkpoint is None:
        from ros_harness import build_tiny_checkpoint

        checkpoint = build_tiny_checkpoint(Path(tempfile.mkdtemp(prefix="bench-ckpt-")) / "policy",
                                           max_new_tokens=16)
        from deder_planner_node.modeling_planner import PlanningPolicy  # plans: 8 tokens, beam 3

        planner = PlanningPolicy.from_pretrained(checkpoint / "planner")
        planner.config.max_new_tokens = 8
        planner.save_pretrained(checkpoint / "planner")
        kg_file = checkpoint / "kg_config.json"
        kg_file.write_text(json.dumps(json.loads(kg_file.read_text()) | {"encoder": args.encoder}))
    floor = rclpy_round_trip_ms()
    report_floor = {"round_trip_ms": floor}
    episodes = observations(args.steps, args.seed)
    local, local_stages = in_process(checkpoint, episodes)
    report = {"in_process_ms": local, "in_process_stages_ms": local_stages, "rclpy_floor": report_floor}
    for label, single in (("three_processes", False), ("single_process", True)):
        report[label] = through_stack(checkpoint, episodes, single, args.flood_hz, args.flood_seconds)
    med = statistics.median
    print(f"steps: {len(local)} lockstep; flood {args.flood_hz:g} Hz for {args.flood_seconds:g} s; "
          f"torch threads 1 per process; load average {psutil.getloadavg()[0]:.1f} on {psutil.cpu_count()} CPUs")
    print(f"in-process DederPolicy.act: median {med(local):.1f} ms, p99 {percentile(local, 99):.1f} ms; stages "
          + ", ".join(f"{k} {med(local_stages[k]):.1f}" for k in STAGES) + " ms")
    if floor:
        print(f"rclpy floor: round trip to an echo process median {med(floor):.2f} ms, p99 "
              f"{percentile(floor, 99):.2f} ms (a step makes 4 one-way hops)")
    for label in ("three_processes", "single_process"):
        r = report[label]
        print(f"{label:16s} e2e: median {med(r['e2e_ms']):.1f} ms, p99 {percentile(r['e2e_ms'], 99):.1f} ms; "
              f"transport+graph overhead (e2e - stage time): median {med(r['transport_ms']):.2f} ms, "
              f"p99 {percentile(r['transport_ms'], 99):.2f} ms; e2e - in-process median "
              f"{med(r['e2e_ms']) - med(local):+.1f} ms")
        print(f"{'':16s} stages inside the nodes: " + ", ".join(f"{k} {med(r['stages_ms'][k]):.1f}" for k in STAGES)
              + " ms")
        hops = {k: med([w.get(k, 0.0) for w in r["waits_ms"]]) for k in ("wait_reasoner", "wait_planner")}
        print(f"{'':16s} median hop waits: kg->reasoner {hops['wait_reasoner']:.2f} ms, "
              f"reasoner->planner {hops['wait_planner']:.2f} ms")
        print(f"{'':16s} flood: {r['flood_sent']} observations in {r['flood_s']:.1f} s, {r['flood_served']} planned "
              f"({r['flood_served'] / r['flood_s']:.2f} plans/s sustained, the rest folded in as stale); "
              f"resident memory {sum(r['rss_mb'].values()):.0f} MiB "
              f"({', '.join(f'{k} {v:.0f}' for k, v in r['rss_mb'].items())})")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
