"""Benchmark of the bag recorder: throughput without loss, and bag size per simulated day.

Usage::

    .venv/bin/python bench/bench_bag.py [--json] [--rates 1000,2000,...] [--seconds S]
                                        [--skip-day]

Throughput: one recorder process (``aps_bag.recorder_node``, as the harness starts it) on a
leased ROS_DOMAIN_ID; for each target rate a *separate publisher process* sends a burst of
PlantState messages on ``/plant/state`` (``rate * seconds`` messages, paced by the wall clock,
with the graph's publisher QoS ``aps_common.topics.DATA_QOS``) once its publisher has matched
the recorder. This process follows the recorder's progress reports (StepSync ``step = -2`` on
its sync topic) until the recorder has written everything published so far, or has made no
progress for 3 s. Per level: ``achieved_rate`` (what the publisher managed), ``recorded``,
``lost`` (published - recorded) and ``recorder_rate`` (messages / time from the first publish
until the recorder had written the last one). ``max_rate_without_loss`` is the highest
achieved publish rate of a level with ``lost == 0``; ``max_recorder_rate`` the best
``recorder_rate`` seen (its sustained write rate).

Bag size: one 288-step (one simulated day) lockstep run through the harness with recording,
for ``self-triggered`` and ``periodic``: bytes of the bag directory, messages, bytes/message.

With ``--json`` exactly one JSON object is printed on stdout; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "offline/configs/paper.yaml"
DAY = ROOT / "scenarios/paper_day.yaml"
DEFAULT_RATES = (1000, 2000, 5000, 10000, 15000, 20000, 50000)
STALL_S = 3.0


def log(msg: str) -> None:
    print(f"[bench_bag] {msg}", file=sys.stderr, flush=True)


# ----- publisher process -----------------------------------------------------------------------
def publisher_main(n: int, rate: float, level: int, wait_s: float = 60.0) -> int:
    """Child process: publish ``n`` PlantStates at ``rate``/s; print one JSON line."""
    import rclpy
    from aps_common.topics import DATA_QOS, PLANT_STATE
    from aps_msgs.msg import PlantState
    from builtin_interfaces.msg import Time
    from rclpy.duration import Duration

    rclpy.init()
    node = rclpy.create_node(f"bench_publisher_{level}")
    pub = node.create_publisher(PlantState, PLANT_STATE, DATA_QOS)
    deadline = time.monotonic() + wait_s
    while pub.get_subscription_count() < 1:
        if time.monotonic() > deadline:
            print(json.dumps({"error": "no subscriber"}))
            return 1
        time.sleep(0.01)
    msgs = [PlantState(stamp=Time(sec=level * 1_000_000 + i // 1000, nanosec=(i % 1000) * 1000),
                       step=i, state=[1.0 * i, -2.0, 3.5], disturbance=[0.5], input=[0.25],
                       glucose_mg_dl=110.0 + i % 30) for i in range(n)]
    failed = 0
    t_first = time.time()
    t0 = time.perf_counter()
    i = 0
    while i < n:  # publish what is due, then sleep ~0.5 ms (no busy wait stealing a core)
        due = min(n, int((time.perf_counter() - t0) * rate) + 1)
        while i < due:
            try:
                pub.publish(msgs[i])
            except Exception:  # noqa: BLE001 - a failed publish counts as not published
                failed += 1
            i += 1
        if i < n:
            time.sleep(max(0.0, min(0.0005, t0 + i / rate - time.perf_counter())))
    wall = time.perf_counter() - t0
    t_last = time.time()
    acked = pub.wait_for_all_acked(Duration(seconds=30))
    print(json.dumps({"published": n - failed, "failed": failed, "wall_s": wall,
                      "achieved_rate": (n - failed) / wall if wall > 0 else None,
                      "t_first": t_first, "t_last": t_last, "all_acked": bool(acked)}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


# ----- throughput ------------------------------------------------------------------------------
def throughput(rates: list[int], seconds: float, workdir: Path) -> dict:
    import rclpy
    from aps_bag.bagfile import BagReader
    from aps_bringup.processes import DomainLease, ros_env
    from aps_common.graph_node import RECORDER_STATUS_STEP
    from aps_common.topics import LATCHED_QOS, PLANT_STATE, RUN_INFO, sync_topic
    from aps_msgs.msg import RunInfo, StepSync
    from rclpy.executors import SingleThreadedExecutor

    lease = DomainLease()
    env = ros_env(lease.domain_id)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    bag = workdir / "throughput_bag"
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=lease.domain_id)
    node = rclpy.create_node("bench_bag", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    status: dict[str, int] = {}
    beat: dict[str, int] = {}

    def on_sync(m: StepSync) -> None:
        if m.step == RECORDER_STATUS_STEP:
            status.clear()
            status.update(zip(m.topics, m.published_counts))
        elif m.step == -1:
            beat.update(zip(m.topics, m.published_counts))
    node.create_subscription(StepSync, sync_topic("recorder"), on_sync, 10)
    info_pub = node.create_publisher(RunInfo, RUN_INFO, LATCHED_QOS)
    rec_log = open(workdir / "recorder.log", "wb")  # noqa: SIM115
    rec = subprocess.Popen([sys.executable, "-m", "aps_bag.recorder_node", "--ros-args",
                            "-r", "__node:=recorder", "-p", f"output:={bag}",
                            "-p", "overwrite:=true"], env=env, stdout=rec_log,
                           stderr=subprocess.STDOUT, start_new_session=True)
    levels = []
    try:
        deadline = time.monotonic() + 60
        while beat.get(f"sub:{RUN_INFO}", -1) < 0 or info_pub.get_subscription_count() < 2:
            if time.monotonic() > deadline or rec.poll() is not None:
                raise RuntimeError("recorder did not come up: "
                                   + (workdir / "recorder.log").read_text()[-500:])
            ex.spin_once(timeout_sec=0.05)
        info_pub.publish(RunInfo(system_name="bench", policy="bench", steps=0))
        expected = 0
        for level, rate in enumerate(rates, start=1):
            n = int(min(max(rate * seconds, 1000), 200_000))
            log(f"rate {rate}/s: publishing {n} PlantState messages from a separate process")
            pub = subprocess.Popen([sys.executable, __file__, "--publisher", str(n), str(rate),
                                    str(level)], env=env, stdout=subprocess.PIPE, text=True)
            while pub.poll() is None:
                ex.spin_once(timeout_sec=0.05)
            res = json.loads(pub.stdout.read().strip().splitlines()[-1])
            if "error" in res:
                raise RuntimeError(f"publisher: {res['error']}")
            expected += res["published"]
            last_n, last_change = status.get(PLANT_STATE, 0), time.monotonic()
            t_done = None
            while True:
                got = status.get(PLANT_STATE, 0)
                if got >= expected:
                    t_done = time.time()
                    break
                if got != last_n:
                    last_n, last_change = got, time.monotonic()
                elif time.monotonic() - last_change > STALL_S:
                    break
                ex.spin_once(timeout_sec=0.02)
            recorded_total = status.get(PLANT_STATE, 0)
            prev = sum(lv["recorded"] for lv in levels)
            recorded = recorded_total - prev
            lv = {"target_rate": rate, "messages": n, "published": res["published"],
                  "publish_failures": res["failed"],
                  "achieved_rate": round(res["achieved_rate"], 1),
                  "recorded": recorded, "lost": res["published"] - recorded,
                  "recorder_rate": (round(res["published"] / (t_done - res["t_first"]), 1)
                                    if t_done else None)}
            levels.append(lv)
            expected = recorded_total  # next level counts from what is really there
            log(f"  achieved {lv['achieved_rate']}/s, recorded {recorded}, lost {lv['lost']}, "
                f"recorder {lv['recorder_rate']}/s")
    finally:
        if rec.poll() is None:
            os.killpg(rec.pid, signal.SIGINT)
            try:
                rec.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(rec.pid, signal.SIGKILL)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        lease.release()
    in_bag = BagReader(bag).topics[PLANT_STATE].count if (bag / "metadata.yaml").is_file() \
        else None
    ok = [lv for lv in levels if lv["lost"] == 0]
    return {
        "levels": levels,
        "max_rate_without_loss": max((lv["achieved_rate"] for lv in ok), default=None),
        "max_recorder_rate": max((lv["recorder_rate"] or 0 for lv in levels), default=None),
        "bag_plant_states": in_bag,
        "bag_plant_states_expected": sum(lv["published"] for lv in levels),
    }


# ----- bag size per simulated day ------------------------------------------------------------------
def bag_per_day(workdir: Path) -> dict:
    from aps_bag.bagfile import BagReader
    from aps_bringup.harness import RunConfig, run

    out = {}
    for policy in ("self-triggered", "periodic"):
        log(f"288-step {policy} run with recording")
        s = run(RunConfig(system_file=str(PAPER), scenario_file=str(DAY), policy=policy,
                          steps=288, out_dir=str(workdir / policy), record=True,
                          connect_timeout_s=120))
        bag = Path(s["bag_dir"])
        size = sum(f.stat().st_size for f in bag.iterdir() if f.is_file())
        r = BagReader(bag)
        data_bytes = sum(len(m.data) for m in r.messages())
        out[policy] = {
            "bag_bytes": size, "bag_kib": round(size / 1024, 1),
            "messages": r.message_count, "bytes_per_message": round(size / r.message_count, 1),
            "cdr_payload_bytes": data_bytes, "transmissions": s["transmissions"],
            "messages_lost": s["bag_messages_lost"], "run_s": s["run_s"], "wall_s": s["wall_s"],
            "per_topic": s["bag_counts"],
        }
        log(f"  {size / 1024:.1f} KiB, {r.message_count} messages, "
            f"lost {s['bag_messages_lost']}")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--rates", default=",".join(map(str, DEFAULT_RATES)),
                   help="target publish rates (messages/s), comma-separated")
    p.add_argument("--seconds", type=float, default=2.0, help="burst length per rate")
    p.add_argument("--skip-day", action="store_true", help="skip the 288-step bag size runs")
    p.add_argument("--publisher", nargs=3, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.publisher:
        n, rate, level = args.publisher
        return publisher_main(int(n), float(rate), int(level))
    workdir = Path(tempfile.mkdtemp(prefix="bench_bag_"))
    result: dict = {"meta": {"python": platform.python_version(), "cpus": os.cpu_count(),
                             "load_average_1_5_15": list(os.getloadavg())}}
    try:
        result["throughput"] = throughput([int(r) for r in args.rates.split(",")],
                                          args.seconds, workdir)
        if not args.skip_day:
            result["bag_per_simulated_day"] = bag_per_day(workdir)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    if args.json:
        print(json.dumps(result))
        return 0
    t = result["throughput"]
    print("recorder throughput (PlantState bursts from a separate process):")
    print(f"  {'target/s':>9s} {'achieved/s':>11s} {'published':>10s} {'recorded':>9s} "
          f"{'lost':>6s} {'recorder/s':>11s}")
    for lv in t["levels"]:
        print(f"  {lv['target_rate']:9d} {lv['achieved_rate']:11.1f} {lv['published']:10d} "
              f"{lv['recorded']:9d} {lv['lost']:6d} {lv['recorder_rate'] or float('nan'):11.1f}")
    print(f"  max rate without loss: {t['max_rate_without_loss']} msg/s; recorder sustained "
          f"up to {t['max_recorder_rate']} msg/s")
    for pol, d in result.get("bag_per_simulated_day", {}).items():
        print(f"bag per simulated day ({pol}): {d['bag_kib']} KiB, {d['messages']} messages, "
              f"{d['bytes_per_message']} B/message, lost {d['messages_lost']}")
    print(f"load average: {result['meta']['load_average_1_5_15']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
