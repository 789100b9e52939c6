"""Executor dispatch cost: a message through a chain of relay processes, per executor kind.

Each relay process subscribes to ``/bench/hop<i>`` and republishes on ``/bench/hop<i+1>`` the way the
DeDer model nodes do: the subscription (a reentrant group) parks the message and kicks a
``deder_ros_common.lane.InferenceLane``, whose callback (in its own callback group) publishes. The client
times publish -> receipt through the chain and each relay reports the CPU time it spent. Kinds:

* ``stock``: rclpy's ``MultiThreadedExecutor`` (4 threads);
* ``handoff``: ``deder_ros_common.executor.handoff_executor`` (4 threads, its leader/follower ``spin()``),
  what the nodes spin on;
* ``single``: rclpy's ``SingleThreadedExecutor`` (the floor; no inference beside receipt).

    python benchmarks/bench_executor.py --hops 3 --messages 200 --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import subprocess
import sys
import threading
import time

RELAY = r"""
import sys, time
import rclpy
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from std_msgs.msg import String
from deder_ros_common.executor import handoff_executor
from deder_ros_common.lane import InferenceLane
from deder_ros_common.slots import LatestSlot

kind, src, dst = sys.argv[1:4]
rclpy.init()
node = rclpy.create_node("relay_" + dst.strip("/").replace("/", "_"))
pub = node.create_publisher(String, dst, 10)
slot = LatestSlot()
step = [0]

def infer():
    data = slot.take()
    if data is not None:
        pub.publish(String(data=data))

lane = InferenceLane(node, infer, slot.pending)

def on_msg(msg):
    step[0] += 1
    slot.offer(0, step[0], msg.data)
    lane.kick()

node.create_subscription(String, src, on_msg, 10, callback_group=lane.receipt)
executor = {"stock": lambda: MultiThreadedExecutor(num_threads=4), "handoff": lambda: handoff_executor(4),
            "single": SingleThreadedExecutor}[kind]()
executor.add_node(node)
start = time.process_time()
try:
    executor.spin()
except BaseException:
    pass
print(f"CPU_S {time.process_time() - start:.4f}", flush=True)
"""


def run_chain(kind: str, hops: int, messages: int, payload_bytes: int, domain: int) -> dict:
    """Latency through ``hops`` relays of ``kind`` and each relay's CPU seconds per message."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    from deder_training.ros.graph_client import ros_env

    env = {**os.environ, **ros_env(domain)}
    relays = [subprocess.Popen([sys.executable, "-c", RELAY, kind, f"/bench/hop{i}", f"/bench/hop{i + 1}"], env=env,
                               stdout=subprocess.PIPE, text=True) for i in range(hops)]
    os.environ.update(ros_env(domain))
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("bench_executor_client", context=context)
        pub = node.create_publisher(String, "/bench/hop0", 10)
        got, arrivals = threading.Event(), []

        def on_reply(_msg) -> None:
            arrivals.append(time.perf_counter())
            got.set()

        node.create_subscription(String, f"/bench/hop{hops}", on_reply, 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        deadline = time.monotonic() + 60.0  # discovery of the whole chain: probe until one comes back
        while True:
            got.clear()
            pub.publish(String(data="probe"))
            if got.wait(0.5):
                break
            if time.monotonic() > deadline:
                raise RuntimeError(f"{kind}: the relay chain did not connect within 60 s")
        payload = "x" * payload_bytes
        latencies = []
        for _ in range(messages):
            got.clear()
            sent = time.perf_counter()
            pub.publish(String(data=payload))
            if not got.wait(10.0):
                raise RuntimeError(f"{kind}: a message was lost in the chain")
            latencies.append((arrivals[-1] - sent) * 1000.0)
            time.sleep(0.005)  # let the relays go idle between messages, as between planning steps
        executor.shutdown()
        node.destroy_node()
    finally:
        context.try_shutdown()
        for relay in relays:
            relay.send_signal(2)
    cpu = []
    for relay in relays:
        out, _ = relay.communicate(timeout=20)
        cpu += [float(line.split()[1]) for line in out.splitlines() if line.startswith("CPU_S")]
    latencies.sort()
    return {"kind": kind, "hops": hops, "messages": messages,
            "median_ms": statistics.median(latencies), "p90_ms": latencies[int(0.9 * (len(latencies) - 1))],
            "per_hop_ms": statistics.median(latencies) / (hops + 1),  # hops relays = hops + 1 DDS legs
            "relay_cpu_ms_per_message": 1000.0 * statistics.fmean(cpu) / messages if cpu else float("nan")}


def main() -> None:
    """Parse arguments, measure each kind, print a table and optionally write JSON."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--kinds", nargs="+", default=["stock", "handoff", "single"],
                        choices=["stock", "handoff", "single"], help="executors to measure")
    parser.add_argument("--hops", type=int, default=3, help="relay processes in the chain (the stack has 3 nodes)")
    parser.add_argument("--messages", type=int, default=200, help="timed messages per kind")
    parser.add_argument("--payload-bytes", type=int, default=2000, help="String size (a KG payload is ~1-2 kB)")
    parser.add_argument("--seed", type=int, default=0, help="seeds the ROS domain id")
    parser.add_argument("--json", help="also write the numbers here")
    args = parser.parse_args()
    rng = random.Random(args.seed)
    rows = [run_chain(kind, args.hops, args.messages, args.payload_bytes, rng.randint(101, 232)) for kind in args.kinds]
    print(f"{'executor':10s} {'median ms':>10s} {'p90 ms':>8s} {'per DDS leg':>12s} {'relay CPU ms/msg':>17s}")
    for r in rows:
        print(f"{r['kind']:10s} {r['median_ms']:10.2f} {r['p90_ms']:8.2f} {r['per_hop_ms']:12.2f} "
              f"{r['relay_cpu_ms_per_message']:17.2f}")
    print(f"({args.hops} relays, {args.payload_bytes}-byte String; 1-min load average {os.getloadavg()[0]:.1f})")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"args": vars(args), "results": rows, "load_average": os.getloadavg()}, fh, indent=2)


if __name__ == "__main__":
    main()
