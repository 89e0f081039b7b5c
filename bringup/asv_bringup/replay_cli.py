"""Replay a recorded bag onto live ROS topics (like ``ros2 bag play --clock``): the command line
of ``python3 bringup/replay.py`` and ``ros2 run asv_bringup replay``.

    python3 bringup/replay.py BAG [--rate X] [--topics T ...] [--loop] [--start-offset S]
                              [--domain-id N] [--no-clock] [--delay S] [--clock-rate HZ]
    python3 bringup/replay.py BAG --to-rerun OUT.rrd [--topics T ...]

BAG is a bag directory (metadata.yaml + .mcap, as the recorder writes it) or one .mcap file; a
bag whose recorder was killed (no MCAP summary) replays what its finished chunks hold.
Discovery stays on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST); the domain is
ROS_DOMAIN_ID or --domain-id. Exit codes: 0 done (or Ctrl-C), 1 bad bag/arguments.

Other modes hook in through :func:`build_parser` (add arguments) and :func:`main` (dispatch).
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="replay.py", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("bag", type=Path, help="bag directory or .mcap file")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1)")
    p.add_argument("--topics", nargs="+", default=[], metavar="T", help="replay only these topics")
    p.add_argument("--loop", action="store_true", help="start over when the bag ends")
    p.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                   help="skip the first S seconds of bag time")
    p.add_argument("--domain-id", type=int, default=None, metavar="N",
                   help="ROS domain id (default: ROS_DOMAIN_ID or 0)")
    p.add_argument("--no-clock", action="store_true",
                   help="do not publish /clock (a recorded /clock is then replayed as recorded)")
    p.add_argument("--delay", type=float, default=1.0, metavar="S",
                   help="wall seconds between creating the publishers and the first message (default 1)")
    p.add_argument("--clock-rate", type=float, default=40.0, metavar="HZ",
                   help="/clock publishing rate in wall Hz (default 40)")
    p.add_argument("--to-rerun", type=Path, default=None, metavar="OUT.rrd",
                   help="do not replay: convert the bag into a rerun recording (asv_bringup.viz) and exit")
    return p


def run_to_rerun(args) -> int:
    from asv_bringup import bag, viz
    try:
        counts = viz.bag_to_rerun(args.bag, args.to_rerun, topics=args.topics or None)
    except bag.BagError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 1
    print(f"[replay] {args.to_rerun}: {sum(counts.values())} messages from {len(counts)} topics "
          f"(open it with: rerun {args.to_rerun})", flush=True)
    return 0


def settings_from_args(args):
    from asv_bringup.replay import ReplaySettings
    return ReplaySettings(rate=args.rate, topics=tuple(args.topics), loop=args.loop,
                          start_offset_s=args.start_offset, clock=not args.no_clock,
                          clock_rate_hz=args.clock_rate, delay_s=args.delay)


def run_replay(args) -> int:
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if args.domain_id is not None:
        if not 0 <= args.domain_id <= 232:
            print(f"replay: --domain-id {args.domain_id} is outside 0..232", file=sys.stderr)
            return 1
        os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    from asv_bringup import bag
    from asv_bringup.replay import ReplayNode, clock_topic_of, play, select_topics
    try:
        settings = settings_from_args(args)
        clock_topic = clock_topic_of(args.bag)
        topics = select_topics(bag.read_topics(args.bag), settings.topics, settings.clock, clock_topic)
    except (ValueError, bag.BagError) as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 1

    import rclpy
    from rclpy.signals import SignalHandlerOptions
    # Python's own SIGINT handling: Ctrl-C raises KeyboardInterrupt in the replay loop
    rclpy.init(args=["--ros-args"], signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = ReplayNode(topics, clock=settings.clock, clock_topic=clock_topic)
        play(args.bag, settings, node, topics)
        node.wait_acked(2.0)
    except KeyboardInterrupt:
        print("[replay] interrupted", flush=True)
    except bag.BagError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.destroy()
        rclpy.try_shutdown()
    return 0


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.to_rerun is not None:
        return run_to_rerun(args)
    return run_replay(args)


def console_main() -> None:
    """The ``replay`` console script (``ros2 run asv_bringup replay BAG ...``)."""
    sys.exit(main(sys.argv[1:]))


if __name__ == "__main__":
    console_main()
