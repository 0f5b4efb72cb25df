"""``aps-bag``: tools for rosbag2 (MCAP) bags of APS runs (and other ROS 2 bags).

  aps-bag info BAG [--json]        duration, message counts per topic, types (ros2 bag info)
  aps-bag count BAG [--json]       CGM transmissions vs a periodic scheme, gap histogram, gaps <= α
  aps-bag replay BAG [options]     publish the bag's messages in recorded order (ros2 bag play)
  aps-bag report BAG --out DIR     figures (PNG) and one self-contained HTML page
  aps-bag reindex BAG              rebuild metadata.yaml from the .mcap (e.g. after a SIGKILL)
  aps-bag serve BAG [--port P]     serve the bag to Foxglove (WebSocket, play/pause/seek)

Exit codes: 0 ok, 2 bad input (no such bag, unknown topic, bad option), 1 failure.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from pathlib import Path
from typing import Any

from aps_offline.system import ConfigError

from .bagfile import BagError, BagReader, reindex

EXIT_BAD_INPUT = 2


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    return str(n)


def _stamp(ns: int) -> str:
    t = time.gmtime(ns // 1_000_000_000)
    return (time.strftime("%b %d %Y %H:%M:%S", t) + f".{ns % 1_000_000_000:09d} "
            f"({ns // 1_000_000_000}.{ns % 1_000_000_000:09d})")


def info(bag: str) -> dict[str, Any]:
    """What ``aps-bag info`` shows, as a dict."""
    r = BagReader(bag)
    t0, t1 = r.time_range()
    meta = r.metadata or {}
    return {
        "bag": str(bag),
        "files": [f.name for f in r.files],
        "size_bytes": sum(f.stat().st_size for f in r.files),
        "storage_id": meta.get("storage_identifier", "mcap"),
        "metadata_version": meta.get("version"),
        "ros_distro": meta.get("ros_distro"),
        "has_metadata": r.metadata is not None,
        "truncated_files": [f.name for f in r.truncated],
        "duration_s": (t1 - t0) / 1e9,
        "start_ns": t0,
        "end_ns": t1,
        "messages": r.message_count,
        "topics": [{"name": t.name, "type": t.type, "count": t.count,
                    "serialization_format": t.serialization_format,
                    "type_description_hash": t.type_hash}
                   for t in r.topics.values()],
    }


def format_info(d: dict[str, Any]) -> str:
    """``ros2 bag info``-style text."""
    lines = [
        f"Files:             {', '.join(d['files'])}",
        f"Bag size:          {_size(d['size_bytes'])}",
        f"Storage id:        {d['storage_id']}",
        f"ROS Distro:        {d['ros_distro'] or 'unknown'}",
        f"Duration:          {d['duration_s']:.9f}s",
        f"Start:             {_stamp(d['start_ns'])}",
        f"End:               {_stamp(d['end_ns'])}",
        f"Messages:          {d['messages']}",
    ]
    for i, t in enumerate(d["topics"]):
        head = "Topic information: " if i == 0 else " " * 19
        lines.append(f"{head}Topic: {t['name']} | Type: {t['type']} | Count: {t['count']} | "
                     f"Serialization Format: {t['serialization_format']}")
    if not d["has_metadata"]:
        lines.append("(no metadata.yaml: counts from the .mcap file; `aps-bag reindex` "
                     "rebuilds it)")
    if d["truncated_files"]:
        lines.append(f"(truncated, complete chunks only: {', '.join(d['truncated_files'])})")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The ``aps-bag`` argument parser."""
    p = argparse.ArgumentParser(prog="aps-bag", description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="\n".join(__doc__.splitlines()[2:]))
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("info", help="duration, message counts per topic, types")
    s.add_argument("bag")
    s.add_argument("--json", action="store_true", help="one JSON object")
    s = sub.add_parser("count", help="CGM transmissions read from the bag")
    s.add_argument("bag")
    s.add_argument("--json", action="store_true", help="one JSON object")
    s = sub.add_parser("replay", help="publish the bag's messages (like ros2 bag play)")
    s.add_argument("bag")
    s.add_argument("-r", "--rate", type=float, default=1.0,
                   help="rate factor on the recorded timing (0: as fast as possible)")
    s.add_argument("--topics", nargs="+", metavar="TOPIC", help="replay only these topics")
    s.add_argument("-l", "--loop", action="store_true", help="repeat until interrupted")
    s.add_argument("--loops", type=int, default=None, help="repeat N times")
    s.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                   help="skip the first S seconds (bag time)")
    s.add_argument("--clock", action="store_true",
                   help="publish /clock from the log times (instead of the bag's /clock)")
    s.add_argument("--wait-for-subscribers", type=float, default=0.0, metavar="S",
                   help="wait up to S seconds until every topic has a subscriber")
    s.add_argument("--ack-timeout", type=float, default=10.0, metavar="S",
                   help="at the end, wait up to S s until reliable subscribers acknowledged")
    s = sub.add_parser("report", help="figures and an HTML page")
    s.add_argument("bag")
    s.add_argument("--out", required=True, help="output directory")
    s = sub.add_parser("serve", help="serve the bag to Foxglove (WebSocket, playback control)")
    s.add_argument("bag")
    s.add_argument("--host", default="127.0.0.1", help="address to listen on (%(default)s)")
    s.add_argument("--port", type=int, default=8765, help="port (%(default)s; 0: any free)")
    s.add_argument("--speed", type=float, default=1.0,
                   help="initial playback speed factor (Foxglove can change it)")
    s.add_argument("--play", action="store_true",
                   help="start playing at once (default: paused until a client plays)")
    s = sub.add_parser("reindex", help="rebuild metadata.yaml from the .mcap file(s)")
    s.add_argument("bag")
    s.add_argument("--no-repair", action="store_true",
                   help="do not rewrite a truncated .mcap (only write metadata.yaml)")
    return p


def _replay(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from .replay import Player

    check_replay_args(args)
    loops = 0 if args.loop else (args.loops if args.loops is not None else 1)
    stop: list[int] = []
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, lambda s, _f: stop.append(s))
    signal.signal(signal.SIGTERM, lambda s, _f: stop.append(s))
    player = None
    try:
        player = Player(args.bag, args.topics, clock=args.clock,
                        log=lambda s: print(f"aps-bag replay: {s}", file=sys.stderr))
        if args.wait_for_subscribers > 0:
            player.wait_for_subscribers(args.wait_for_subscribers)
        t0 = time.monotonic()
        counts = player.play(args.rate, args.start_offset, loops, stop=lambda: bool(stop))
        if args.ack_timeout > 0 and not stop:
            player.wait_for_all_acked(args.ack_timeout)
        print(json.dumps({"published": counts, "messages": sum(counts.values()),
                          "wall_s": round(time.monotonic() - t0, 3),
                          "skipped": player.skipped}))
    finally:
        if player is not None:
            player.close()
        rclpy.try_shutdown()
    return 0


def check_replay_args(args: argparse.Namespace) -> None:
    """Refuse replay options that are not finite and in range (NaN compares false with every
    bound, so each is checked explicitly)."""
    for opt, v in (("--rate", args.rate), ("--start-offset", args.start_offset),
                   ("--wait-for-subscribers", args.wait_for_subscribers),
                   ("--ack-timeout", args.ack_timeout)):
        if not math.isfinite(v) or v < 0:
            raise BagError(f"{opt} must be a finite number >= 0, got {v}")
    if args.loops is not None and args.loops < 1:  # 0 would mean "forever" (that is --loop)
        raise BagError(f"--loops must be >= 1, got {args.loops}")


def _serve(args: argparse.Namespace) -> int:
    import threading

    from .serve import serve

    if not 0 <= args.port <= 65535:
        raise BagError(f"--port must be in 0..65535, got {args.port}")
    if not math.isfinite(args.speed) or args.speed <= 0:
        raise BagError(f"--speed must be a finite number > 0, got {args.speed}")
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())

    def ready(server: Any, reader: BagReader) -> None:
        t0, t1 = reader.time_range()
        print(f"serving {args.bag} ({reader.message_count} messages, {(t1 - t0) / 1e9:g} s) "
              f"on ws://{args.host}:{server.port}", flush=True)

    sent = serve(args.bag, args.host, args.port, args.speed, args.play, ready, stop)
    print(f"stopped: {sent} messages sent", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``aps-bag``."""
    args = build_parser().parse_args(argv)
    try:
        if args.command in ("info", "count", "report", "replay", "serve") and not Path(args.bag).exists():
            raise BagError(f"{args.bag}: no such bag")
        if args.command == "info":
            d = info(args.bag)
            print(json.dumps(d, indent=2) if args.json else format_info(d))
        elif args.command == "count":
            from .analysis import count, format_count, incomplete_warning

            c = count(args.bag)
            print(json.dumps(c) if args.json else format_count(c))
            warning = incomplete_warning(c)
            if warning is not None and args.json:
                print(f"aps-bag count: warning: {warning}", file=sys.stderr)
        elif args.command == "replay":
            return _replay(args)
        elif args.command == "serve":
            return _serve(args)
        elif args.command == "report":
            from .report import report

            if Path(args.out).exists() and not Path(args.out).is_dir():
                raise BagError(f"--out: {args.out} exists and is not a directory")
            r = report(args.bag, args.out)
            print(f"report: {r['html']}")
            for f in r["figures"]:
                print(f"figure: {f}")
        elif args.command == "reindex":
            if not Path(args.bag).is_dir():
                raise BagError(f"{args.bag}: not a bag directory")
            meta = reindex(args.bag, repair=not args.no_repair)
            counts = {t["topic_metadata"]["name"]: t["message_count"]
                      for t in meta["topics_with_message_count"]}
            print(f"{Path(args.bag) / 'metadata.yaml'}: {meta['message_count']} messages "
                  f"{json.dumps(counts)}")
    except (BagError, ConfigError) as exc:
        print(f"aps-bag: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


if __name__ == "__main__":
    sys.exit(main())
