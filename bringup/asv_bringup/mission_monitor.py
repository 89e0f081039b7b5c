"""mission_monitor: the launch file's stand-in for run_all.py's supervision of a mission.

    ros2 run asv_bringup mission_monitor --nodes sim_node,mavlink_bridge,... [--rtf 2.0] [--lockstep]
        [--namespace /asv2] [--timeout S] [--record]

Waits until every named node is in the ROS graph (in the namespace), starts the mission the way
run_all.py does (orchestrator.release_simulator: real time, sim_node's rtf from its start hold to
--rtf; lockstep, registers as the gate), follows /sim/mission_status and exits when the mission
ends (completed, or timed out: sim time past --timeout), saying how it ended: 0; 2 when the stack
did not come up or the mission could not start. The launch file shuts the whole launch down when
it exits. Its ROS node is ``run_all`` in the stack's
namespace (the name the simulator's lockstep gate expects), on ROS_DOMAIN_ID.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import time

from . import orchestrator as orch

EXIT_ENDED, EXIT_NOT_UP = 0, 2


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mission_monitor", description=__doc__.split("\n\n")[0])
    p.add_argument("--nodes", required=True, help="comma-separated node names to wait for")
    p.add_argument("--rtf", type=float, default=orch.DEFAULT_RTF, help="real-time factor to release sim_node at")
    p.add_argument("--lockstep", action="store_true", help="register as the lockstep gate instead")
    p.add_argument("--namespace", default="/", help="the stack's namespace")
    p.add_argument("--timeout", type=float, default=None, help="sim seconds after which the mission counts as timed out")
    p.add_argument("--record", action="store_true", help="lockstep: let the recorder subscribe first")
    p.add_argument("--start-timeout", type=float, default=60.0, help="wall seconds for the stack to come up")
    return p


def status_line(outcome: str, st: dict | None) -> str:
    if not st:
        return f"mission {outcome}: no mission status received"
    return (f"mission {outcome}: collected {st['collected']}/{st['total']}, lost {st['lost']}, "
            f"collisions {st['collisions']}, distance {st['distance_travelled_m']:.2f} m, "
            f"sim {st['elapsed_s']:.1f} s, final target {'reached' if st['final_target_reached'] else 'not reached'}")


def _wait_up(monitor, names: list[str], timeout_s: float, stop) -> list[str]:
    deadline = time.monotonic() + timeout_s
    missing = list(names)
    while missing and time.monotonic() < deadline and not stop():
        monitor.spin_once(0.1)
        missing = [n for n in missing if not monitor.node_up(n)]
    return missing


def _follow(monitor, timeout_s: float | None, stop) -> str:
    seen_past_timeout = None
    while not stop():
        monitor.spin_once(0.1)
        outcome = orch.final_outcome(monitor.status)
        if outcome is not None:
            until = time.monotonic() + orch.RECORD_GRACE_WALL_S      # the recorder gets the final status too
            while time.monotonic() < until:
                monitor.spin_once(0.05)
            return outcome
        if timeout_s is not None and monitor.clock_s is not None and monitor.clock_s > timeout_s:
            seen_past_timeout = seen_past_timeout or time.monotonic()
            if time.monotonic() - seen_past_timeout > orch.TIMEOUT_GRACE_WALL_S:
                return "timeout"
    return "interrupted"


def main(argv: list[str] | None = None) -> int:
    args, _ros_args = build_parser().parse_known_args(sys.argv[1:] if argv is None else argv)
    names = [n.strip() for n in args.nodes.split(",") if n.strip()]
    namespace = orch.check_namespace(args.namespace)
    stopping: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _f: stopping.append(signum))
    stop = lambda: bool(stopping)   # noqa: E731
    monitor = orch.Monitor(int(os.environ.get("ROS_DOMAIN_ID", "0")), lockstep=args.lockstep, namespace=namespace)
    try:
        missing = _wait_up(monitor, names, args.start_timeout, stop)
        if stop():
            return EXIT_ENDED
        if missing:
            sys.stdout.write(f"[mission_monitor] not up after {args.start_timeout:.0f} s: {', '.join(missing)}\n")
            return EXIT_NOT_UP
        if args.lockstep and args.record:
            orch.wait_recorder(monitor, 5.0, abort=stop)
        what, reason = orch.release_simulator(monitor, lockstep=args.lockstep, rtf=args.rtf,
                                              start_timeout_s=args.start_timeout, abort=stop)
        if reason is not None:
            sys.stdout.write(f"[mission_monitor] could not start the mission ({what}): {reason}\n")
            return EXIT_NOT_UP
        sys.stdout.write(f"[mission_monitor] all {len(names)} nodes up; mission started ({what})\n")
        sys.stdout.flush()
        outcome = _follow(monitor, args.timeout, stop)
        sys.stdout.write(f"[mission_monitor] {status_line(outcome, monitor.status)}\n")
        sys.stdout.flush()
        return EXIT_ENDED
    finally:
        monitor.close()


def console_main() -> None:
    sys.exit(main())


if __name__ == "__main__":
    console_main()
