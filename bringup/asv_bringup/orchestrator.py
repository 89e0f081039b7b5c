"""The orchestrator behind ``python3 bringup/run_all.py``: starts the stack, supervises it, ends
the run and writes OUT/summary.json (plain Python and rclpy, no launch).

One run:

1. parse flags; load the scenario (a bad one is refused before any process starts: exit 2);
2. start the recorder (unless --no-record), then sim_node, then mavlink_bridge, uav_flow_sensor,
   floater_tracker, drift_predictor, global_planner and dwa_controller together, each as
   ``python -m <module> --ros-args -r __node:=<name> [--params-file bringup/config/<name>.yaml]
   [-p use_sim_time:=true] -p k:=v ...`` in its own process group, output in OUT/logs/<name>.log,
   waiting until they show up in the ROS graph (the bridge and the UAV node send the TF tree);
3. supervise: a child that exits is restarted (same command) up to --max-restarts times --
   except sim_node once the mission has started: the plant (world, clock, collisions) cannot be
   restarted mid-mission honestly, so its death ends the run as failed, with the last mission
   status (collisions included) kept in the summary;
4. end on /sim/mission_status COMPLETED or TIMEOUT, on sim time past --timeout, or on
   Ctrl-C / SIGTERM; stop the children with SIGINT in reverse start order (recorder last),
   escalating to SIGTERM and SIGKILL, and check with psutil that no process is left;
5. write OUT/summary.json (plus asv_bringup.evaluation.mission_metrics, in a child process, when
   that module exists) and print the summary table.

Bounded stop: from the first SIGINT/SIGTERM/SIGHUP the orchestrator ends within --stop-budget wall
seconds (30) whatever the run's size: the node stop phases are cut to fixed shares of the budget
(STOP_SHARES), the evaluation is skipped or killed when the budget runs out, and summary.json says
what was cut (``post_processing``).

With ``--lockstep`` every node runs in lockstep time (asv_common.lockstep): sim_node steps only
when every due node is done, as fast as the computation allows (``--rtf`` caps the pace), and
the orchestrator fails the run naming the node that holds a barrier for ``--lockstep-grace``
wall seconds. Without it the simulator paces itself at ``--rtf`` in wall time (a live boat, the
viewer, a ground station).

Exit codes: 0 mission success, 1 otherwise (failed, timed out, not successful), 2 bad input,
130 on Ctrl-C (SIGINT), 143 on SIGTERM.
"""
from __future__ import annotations

import argparse
import dataclasses
import faulthandler
import importlib
import importlib.util
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any, Callable, Iterable, TextIO

import psutil
from asv_common.status import Diagnostic, DiagnosticLevel

from . import summary as summary_mod
from .config import CONFIG_DIR          # share/asv_bringup/config, or bringup/config in the source tree
from .domain import acquire_domain

REPO = Path(__file__).resolve().parents[2]
# runs/ of the source tree; installed (ros2 launch), runs/ in the working directory
RUNS_DIR = (REPO if (REPO / "bringup" / "run_all.py").is_file() else Path.cwd()) / "runs"

EXIT_OK, EXIT_FAIL, EXIT_USAGE = 0, 1, 2
DEFAULT_RTF = 2.0   # sim s per wall s. Planning takes 0.3-2 s of wall time on 2 shared cores, i.e. rtf x
                    # that in sim time while the floaters drift on; at 3 the last floater is lost more often
DEFAULT_MAVLINK_PORT = 5760
PROGRESS_PERIOD_S = 2.0
TIMEOUT_GRACE_WALL_S = 1.5     # after sim time passes --timeout, wait this long for the final status
RECORD_GRACE_WALL_S = 1.0      # after the final status, before stopping: the recorder gets it into the bag too
# While the stack starts (a few seconds wall on 2 cores), sim_node runs at this real-time factor
# (its smallest) and gets the requested --rtf once every node is up: otherwise the mission clock
# would run (and the uncontrolled boat drift with the current) for --rtf x the start-up time.
HOLD_RTF = 0.01
MONITOR_NODE = "run_all"       # the orchestrator's own ROS node (in the stack's namespace); in lockstep the gate of the start
# Names that stay absolute in the node code and are remapped into the stack's namespace with
# --namespace (two stacks on one domain must not share a clock or a TF tree)
STACK_REMAPPED = ("/clock", "/tf", "/tf_static")
MAVLINK_PORT_STEP = 10         # --namespace without --mavlink-port: the first free of 5760 + 10 k (ArduPilot SITL's instance offset)
DEFAULT_LOCKSTEP_GRACE_S = 60.0  # wall seconds a lockstep barrier may wait before the run fails
DEFAULT_STOP_BUDGET_S = 30.0   # wall seconds from the first stop signal to the orchestrator's exit
# After a stop signal, the end of each stop phase as a share of the stop budget (the rest is for
# the evaluation and the summary): the other nodes' SIGINT and SIGTERM phases, the recorder's, SIGKILL.
STOP_SHARES = {("nodes", signal.SIGINT): 0.30, ("nodes", signal.SIGTERM): 0.40,
               ("recorder", signal.SIGINT): 0.65, ("recorder", signal.SIGTERM): 0.72, ("any", signal.SIGKILL): 0.80}
SUMMARY_RESERVE_S = 1.5        # of the stop budget: what writing the summary and exiting may take
LOCKSTEP_LATENCY_RULE = (
    "lockstep: a plan lands planning_latency_s = {latency} s of sim time after its request (global_planner); "
    "every other node cycle costs no sim time; a message reaches its readers at their next barrier "
    "(one physics step later at the soonest)")


def default_planning_latency_s() -> float:
    from global_planner.latency import PLANNING_LATENCY_S    # not global_planner.replan: its imports cost every run
    return PLANNING_LATENCY_S


@dataclass(frozen=True)
class NodeSpec:
    name: str              # ROS node name (also the config file stem and the log file stem)
    module: str            # python -m <module>
    use_sim_time: bool = True
    lockstep: bool = True  # takes part in lockstep (--lockstep); False: only listens, like the recorder
    executable: str = ""   # console script of the installed package (``ros2 run <package> <executable>``); "" = name

    @property
    def package(self) -> str:
        """The ROS package that installs the node (the module's top-level package)."""
        return self.module.split(".")[0]

    @property
    def console_script(self) -> str:
        return self.executable or self.name


RECORDER = NodeSpec("recorder", "asv_bringup.recorder")
VIEWER = NodeSpec("rerun_viewer", "asv_bringup.rerun_node", executable="viewer")       # --viewer: live rerun web viewer
STACK = (
    NodeSpec("sim_node", "asv_sim.sim_node", use_sim_time=False),
    NodeSpec("mavlink_bridge", "asv_mavlink.bridge_node"),
    NodeSpec("uav_flow_sensor", "uav_flow_sensor.node"),
    NodeSpec("floater_tracker", "drift_predictor.tracker_node"),
    NodeSpec("drift_predictor", "drift_predictor.predictor_node"),
    NodeSpec("global_planner", "global_planner.node"),
    NodeSpec("dwa_controller", "dwa_controller.node"),
)
NODE_ALIASES = {"asv_sim": "sim_node"}


class UsageError(Exception):
    """Bad input (flags, scenario, --out): the run is refused before any process starts."""


class StartError(Exception):
    """A node could not be started (module missing, did not come up, died while starting)."""


# --------------------------------------------------------------------------------------------
# command line


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="run_all.py",
        description="Run the UAV-ASV cleaning stack on a scenario: start every node, supervise "
                    "them, stop on mission end / timeout / Ctrl-C, write OUT/summary.json.",
        epilog="Exit codes: 0 successful mission, 1 otherwise, 2 bad input, 130 Ctrl-C, 143 SIGTERM.")
    p.add_argument("--scenario", default="uniform_0p10",
                   help="scenario name (file stem under bringup/scenarios/), path to a YAML file or "
                        "random:SEED (generated, written to OUT/scenario.yaml) (default: %(default)s)")
    p.add_argument("--list-scenarios", action="store_true", help="list the scenarios and exit")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default: runs/<YYYYmmdd-HHMMSS>-<scenario>)")
    p.add_argument("--seed", type=int, default=0, help="random seed of every node (default: %(default)s)")
    p.add_argument("--rtf", type=float, default=None,
                   help=f"real-time factor of the simulator (default: {DEFAULT_RTF}, i.e. sim time runs "
                        "twice as fast as wall time; use 1 to watch or fly a GCS in real time); with "
                        "--lockstep the most it may run at (default: as fast as the nodes allow)")
    p.add_argument("--lockstep", action="store_true",
                   help="lockstep time: the simulator steps only when every node with work due is done; "
                        "the same seed gives the same mission on any machine load (asv_common.lockstep)")
    p.add_argument("--planning-latency", type=float, default=None, metavar="S",
                   help="--lockstep: sim seconds from a plan's request to its landing (default: the planner's "
                        "planning_latency_s)")
    p.add_argument("--lockstep-grace", type=float, default=DEFAULT_LOCKSTEP_GRACE_S,
                   help="--lockstep: wall seconds a barrier may wait for a node before the run fails "
                        "naming it (default: %(default)s)")
    p.add_argument("--timeout", type=float, default=None,
                   help="mission timeout in sim seconds (default: the scenario's mission.timeout_s)")
    p.add_argument("--nodes", default=None,
                   help="comma-separated node names to start (default: all): "
                        + ", ".join(n.name for n in STACK)
                        + "; 'asv_sim' = sim_node alone, the MAVLink boat for a ground station")
    p.add_argument("--no-record", action="store_true", help="do not start the recorder (no OUT/bag)")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID (default: a free one, see asv_bringup.domain)")
    p.add_argument("--mavlink-port", type=int, default=None,
                   help=f"TCP port of the simulated autopilot on 127.0.0.1 (default: {DEFAULT_MAVLINK_PORT}; "
                        f"with --namespace the first free of {DEFAULT_MAVLINK_PORT} + {MAVLINK_PORT_STEP} k)")
    p.add_argument("--namespace", default="/",
                   help="ROS namespace of the whole stack (e.g. /asv2): every topic, service and node moves "
                        "under it, /clock, /tf and /tf_static are remapped into it, so a second stack runs "
                        "beside the first on the same --domain-id (default: %(default)s)")
    p.add_argument("--mavlink-key-file", type=Path, default=None, metavar="PATH",
                   help="MAVLink 2 signing: a file with the 32-byte key as 64 hex characters, given to the "
                        "simulated autopilot and the bridge (commands only when signed with it; "
                        "docs/mavlink.md). Default: no signing")
    p.add_argument("--predict", choices=("none", "uniform", "field"), default="field",
                   help="drift prediction mode (default: %(default)s)")
    p.add_argument("--planner", choices=("rrt_star", "improved"), default="improved",
                   help="global planner variant (default: %(default)s)")
    p.add_argument("--viewer", action="store_true",
                   help="live rerun web viewer (asv_bringup.rerun_node, served on 127.0.0.1; the URL is printed)")
    p.add_argument("--start-timeout", type=float, default=30.0,
                   help="wall seconds a node may take to appear in the ROS graph (default: %(default)s)")
    p.add_argument("--max-restarts", type=int, default=3,
                   help="restarts per node after an unexpected exit (default: %(default)s)")
    p.add_argument("--stop-budget", type=float, default=DEFAULT_STOP_BUDGET_S, metavar="S",
                   help="wall seconds from Ctrl-C/SIGTERM to the exit: stopping the nodes and the "
                        "evaluation are cut to fit (default: %(default)s)")
    return p


@dataclass(frozen=True)
class RunOptions:
    scenario_name: str
    scenario_path: Path
    seed: int
    rtf: float                           # real time: the pace; lockstep: the cap (0 = none)
    timeout_s: float
    nodes: tuple[NodeSpec, ...]          # in start order, recorder included when recording
    record: bool
    domain_id: int | None
    mavlink_port: int
    predict: str
    planner: str
    viewer: bool
    out_dir: Path
    start_timeout_s: float
    max_restarts: int
    flags: dict                          # the parsed flags, for the recording's metadata
    lockstep: bool = False
    lockstep_grace_s: float = DEFAULT_LOCKSTEP_GRACE_S
    planning_latency_s: float | None = None   # lockstep: passed to the planner (None: its default)
    stop_budget_s: float = DEFAULT_STOP_BUDGET_S  # wall s from the first stop signal to the exit
    mavlink_key_file: str = ""           # MAVLink 2 signing key file ("" = no signing)
    namespace: str = "/"                      # the stack's ROS namespace

    def fqn(self, node: str) -> str:
        """The fully qualified name of one of the stack's nodes (``/asv2/sim_node``)."""
        return qualify(self.namespace, node)


def check_namespace(ns: str) -> str:
    """A ROS namespace as --namespace takes it: absolute, tokens of letters, digits and _ not
    starting with a digit (``/``, ``/asv2``, ``/fleet/asv2``); a trailing / is dropped."""
    import re
    ns = ns.strip()
    if ns != "/":
        ns = ns.rstrip("/")
    if ns != "/" and not re.fullmatch(r"(/[A-Za-z_][A-Za-z0-9_]*)+", ns):
        raise UsageError(f"--namespace must be absolute ROS namespace like /asv2 (letters, digits, _; "
                         f"no token starting with a digit), got {ns!r}")
    return ns


def qualify(namespace: str, name: str) -> str:
    """``name`` (relative) in ``namespace``: ``("/", "sim_node")`` -> ``/sim_node``."""
    return ("" if namespace == "/" else namespace) + "/" + name.lstrip("/")


def mavlink_port(ns: argparse.Namespace, namespace: str, needs_sim: bool) -> int:
    """--mavlink-port, or its default: 5760; with --namespace the first free of 5760 + 10 k."""
    if ns.mavlink_port is not None:
        if not 1 <= ns.mavlink_port <= 65535:
            raise UsageError(f"--mavlink-port must be in 1..65535, got {ns.mavlink_port}")
        if needs_sim and not _port_free(ns.mavlink_port):
            raise UsageError(f"--mavlink-port {ns.mavlink_port}: 127.0.0.1:{ns.mavlink_port} is already in use")
        return ns.mavlink_port
    if namespace == "/" or not needs_sim:
        if needs_sim and not _port_free(DEFAULT_MAVLINK_PORT):
            raise UsageError(f"--mavlink-port {DEFAULT_MAVLINK_PORT}: 127.0.0.1:{DEFAULT_MAVLINK_PORT} is already "
                             "in use (another stack? give it --namespace, or choose --mavlink-port)")
        return DEFAULT_MAVLINK_PORT
    for port in range(DEFAULT_MAVLINK_PORT, DEFAULT_MAVLINK_PORT + 100 * MAVLINK_PORT_STEP, MAVLINK_PORT_STEP):
        if _port_free(port):
            return port
    raise UsageError("no free MAVLink port among 5760 + 10 k: choose --mavlink-port")


def select_nodes(nodes_arg: str | None) -> list[NodeSpec]:
    """The stack nodes named in --nodes (aliases resolved), in start order. UsageError if unknown."""
    if nodes_arg is None:
        return list(STACK)
    by_name = {n.name: n for n in STACK}
    wanted = []
    for raw in nodes_arg.split(","):
        name = raw.strip()
        if not name:
            continue
        name = NODE_ALIASES.get(name, name)
        if name not in by_name:
            raise UsageError(f"--nodes: unknown node '{raw.strip()}' (known: "
                             f"{', '.join(list(by_name) + list(NODE_ALIASES))})")
        wanted.append(name)
    if not wanted:
        raise UsageError("--nodes: no node names given")
    return [n for n in STACK if n.name in wanted]


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def scenario_file(ns: argparse.Namespace, now: datetime | None = None) -> Path:
    """The scenario file of --scenario. ``random:SEED`` is generated (asv_bringup.random_scenario)
    and written to OUT/scenario.yaml, so that the run can be repeated with --scenario
    OUT/scenario.yaml; without --out, ns.out is set here to runs/<stamp>-random_<SEED>."""
    from asv_world.scenario import ScenarioError, resolve_scenario
    from .random_scenario import random_seed, write_scenario

    try:
        seed = random_seed(ns.scenario)
        if seed is None:
            return resolve_scenario(ns.scenario).resolve()
        if ns.out is None:
            ns.out = RUNS_DIR / f"{(now or datetime.now()):%Y%m%d-%H%M%S}-random_{seed}"
        return write_scenario(seed, Path(ns.out).resolve() / "scenario.yaml").resolve()
    except (ScenarioError, RuntimeError) as exc:
        raise UsageError(f"bad scenario: {exc}") from exc


def resolve_options(ns: argparse.Namespace, now: datetime | None = None):
    """Validate the flags and load the scenario. Returns (RunOptions, Scenario); UsageError."""
    from asv_world.scenario import ScenarioError, load_scenario

    path = scenario_file(ns, now)
    try:
        scenario = load_scenario(path)
    except ScenarioError as exc:
        raise UsageError(f"bad scenario: {exc}") from exc
    rtf = (0.0 if ns.lockstep else DEFAULT_RTF) if ns.rtf is None else ns.rtf
    if ns.rtf is not None and not (math.isfinite(ns.rtf) and ns.rtf > 0.0):
        raise UsageError(f"--rtf must be > 0, got {ns.rtf}")
    if not (math.isfinite(ns.lockstep_grace) and ns.lockstep_grace > 0.0):
        raise UsageError(f"--lockstep-grace must be > 0 wall seconds, got {ns.lockstep_grace}")
    latency = ns.planning_latency
    if latency is not None and not (math.isfinite(latency) and 0.0 <= latency <= 60.0):
        raise UsageError(f"--planning-latency must be in 0..60 sim seconds, got {latency}")
    if ns.lockstep and latency is None:
        latency = default_planning_latency_s()
    timeout_s = scenario.timeout_s if ns.timeout is None else ns.timeout
    if not (math.isfinite(timeout_s) and timeout_s > 0.0):
        raise UsageError(f"--timeout must be > 0 sim seconds, got {timeout_s}")
    if ns.domain_id is not None and not 0 <= ns.domain_id <= 232:
        raise UsageError(f"--domain-id must be in 0..232, got {ns.domain_id}")
    namespace = check_namespace(ns.namespace)
    if ns.start_timeout <= 0 or ns.max_restarts < 0:
        raise UsageError("--start-timeout must be > 0 and --max-restarts >= 0")
    if not (math.isfinite(ns.stop_budget) and 2.0 <= ns.stop_budget <= 3600.0):
        raise UsageError(f"--stop-budget must be in 2..3600 wall seconds, got {ns.stop_budget}")
    key_file = ""
    if ns.mavlink_key_file is not None:
        from asv_common.mavlink_signing import KeyFileError, read_key_file
        try:
            read_key_file(ns.mavlink_key_file)
        except KeyFileError as exc:
            raise UsageError(f"--mavlink-key-file: {exc}") from exc
        key_file = str(Path(ns.mavlink_key_file).expanduser().resolve())
    nodes = select_nodes(ns.nodes)
    port = mavlink_port(ns, namespace, any(n.name == "sim_node" for n in nodes))
    record = not ns.no_record
    stamp = (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
    suffix = "" if namespace == "/" else "-" + namespace.strip("/").replace("/", "_")
    out_dir = (ns.out if ns.out is not None else RUNS_DIR / f"{stamp}-{scenario.name}{suffix}").resolve()
    bag = out_dir / "bag"
    if record and bag.exists() and any(bag.iterdir()):
        raise UsageError(f"--out {out_dir}: {bag} already holds a recording (choose another --out)")
    flags = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(ns).items()}
    opts = RunOptions(scenario_name=scenario.name, scenario_path=path, seed=ns.seed, rtf=rtf,
                      timeout_s=float(timeout_s), nodes=tuple(([RECORDER] if record else []) + ([VIEWER] if ns.viewer else []) + nodes),
                      record=record, domain_id=ns.domain_id, mavlink_port=port,
                      predict=ns.predict, planner=ns.planner, viewer=ns.viewer, out_dir=out_dir,
                      start_timeout_s=ns.start_timeout, max_restarts=ns.max_restarts, flags=flags,
                      lockstep=ns.lockstep, lockstep_grace_s=ns.lockstep_grace,
                      planning_latency_s=latency if ns.lockstep else None, stop_budget_s=float(ns.stop_budget),
                      mavlink_key_file=key_file, namespace=namespace)
    return opts, scenario


# --------------------------------------------------------------------------------------------
# node commands


def node_overrides(scenario, opts: RunOptions, metadata_json: str) -> dict[str, dict[str, Any]]:
    """Every parameter the orchestrator passes, per node, from the Scenario and the flags.

    The single table of the contract in docs/ARCHITECTURE.md ("Parameters the orchestrator passes").
    """
    targets = [float(c) for seg in scenario.segments for c in seg.final_target]
    table = {
        "sim_node": {"scenario_path": str(opts.scenario_path), "seed": opts.seed, "rtf": float(opts.rtf),
                     "mavlink_port": opts.mavlink_port, "timeout_s": float(opts.timeout_s)},
        "mavlink_bridge": {"connection": f"tcp:127.0.0.1:{opts.mavlink_port}", "auto_arm": True,
                           "origin_lat_deg": float(scenario.home_lat_deg),
                           "origin_lon_deg": float(scenario.home_lon_deg)},
        "uav_flow_sensor": {"scenario_path": str(opts.scenario_path), "seed": opts.seed},
        "floater_tracker": {},
        "drift_predictor": {"mode": opts.predict},
        "global_planner": {"variant": opts.planner, "seed": opts.seed, "final_targets_xy": targets,
                           "arrive_radius_m": float(scenario.arrive_radius_m),
                           "hull_radius_m": float(scenario.hull_radius_m),
                           "capture_radius_m": float(scenario.capture_radius_m),
                           "boat_speed_mps": float(scenario.max_speed_mps)},
        "dwa_controller": {"max_speed_mps": float(scenario.max_speed_mps),
                           "max_accel_mps2": float(scenario.max_accel_mps2),
                           "hull_radius_m": float(scenario.hull_radius_m),
                           "capture_radius_m": float(scenario.capture_radius_m),
                           "arrive_radius_m": float(scenario.arrive_radius_m)},
        # resume: a restarted recorder continues the run's bag (the run refuses an existing one at its start)
        "recorder": {"output_dir": str(opts.out_dir / "bag"), "metadata_json": metadata_json, "resume": True},
        **({"rerun_viewer": _viewer_parameters(opts)} if opts.viewer else {}),
    }
    if opts.mavlink_key_file:        # signed link; the bridge (SYSID_MYGCS 255) is the only GCS id obeyed
        table["sim_node"].update({"mavlink_key_file": opts.mavlink_key_file, "sysid_enforce": True})
        table["mavlink_bridge"]["mavlink_key_file"] = opts.mavlink_key_file
    if opts.lockstep:
        add_lockstep_overrides(table, opts)
    return table


def lockstep_participants(opts: RunOptions) -> list[str]:
    """The nodes that take part in lockstep: every stack node but the simulator (it coordinates)."""
    return [n.name for n in opts.nodes if n in STACK and n.lockstep and n.name != "sim_node"]


def add_lockstep_overrides(table: dict[str, dict[str, Any]], opts: RunOptions) -> None:
    """``lockstep:=true`` for every participant; the simulator learns whom to wait for, is held
    until the release, waits for the bridge's MAVLink link and paces at most at --rtf."""
    names = lockstep_participants(opts)
    for name in names:
        table[name]["lockstep"] = True
        table[name]["start_type_description_service"] = False     # a cheaper executor wait
    if "global_planner" in names and opts.planning_latency_s is not None:
        table["global_planner"]["planning_latency_s"] = float(opts.planning_latency_s)
    table["sim_node"].pop("rtf", None)
    table["sim_node"].update({
        "lockstep": True, "lockstep_gates": [opts.fqn(MONITOR_NODE)], "lockstep_max_rtf": float(opts.rtf),
        "start_type_description_service": False,
        "lockstep_mavlink_clients": 1 if "mavlink_bridge" in names else 0})
    if names:
        table["sim_node"]["lockstep_participants"] = [opts.fqn(n) for n in names]


def _viewer_parameters(opts: RunOptions) -> dict:
    from .rerun_node import viewer_parameters
    return viewer_parameters(str(opts.scenario_path), f"{opts.scenario_name} seed {opts.seed} (live)")


def param_literal(v: Any) -> str:
    """A value for ``-p name:=<value>``: ROS parses it as YAML, so strings are single-quoted
    (stays a string even when it looks like a number, bool or mapping, e.g. JSON)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"parameter value must be finite, got {v}")
        text = repr(v)
        mantissa, e, exp = text.partition("e")
        if "." not in mantissa:
            mantissa += ".0"        # '1e-07' -> '1.0e-07': a double for YAML 1.1 readers too
        return mantissa + e + exp
    if isinstance(v, str):
        return "'" + v.replace("'", "''") + "'"
    if isinstance(v, (list, tuple)):
        if not v:
            raise ValueError("empty arrays have no type on the command line")
        return "[" + ",".join(param_literal(x) for x in v) + "]"
    raise TypeError(f"unsupported parameter type {type(v).__name__}")


def stack_remappings(namespace: str) -> list[tuple[str, str]]:
    """The absolute names (/clock, /tf, /tf_static) moved into the stack's namespace; none for
    the root namespace."""
    if namespace == "/":
        return []
    return [(topic, f"{namespace}{topic}") for topic in STACK_REMAPPED]


def namespace_arguments(namespace: str) -> list[str]:
    """``--ros-args`` remappings that move a node into the stack's namespace: ``__ns`` (every
    relative name) and the absolute /clock, /tf, /tf_static. Nothing for the root namespace."""
    if namespace == "/":
        return []
    args = ["-r", f"__ns:={namespace}"]
    for src, dst in stack_remappings(namespace):
        args += ["-r", f"{src}:={dst}"]
    return args


def params_file(spec: NodeSpec, config_dir: Path = CONFIG_DIR) -> Path | None:
    """The node's parameter file (config/<name>.yaml), if it has one."""
    path = config_dir / f"{spec.name}.yaml"
    return path if path.is_file() else None


def run_parameters(spec: NodeSpec, overrides: dict[str, Any]) -> dict[str, Any]:
    """The parameters given on top of the node's file: use_sim_time (not in lockstep: lockstep
    nodes take the barriers' time), then the orchestrator's overrides."""
    extra = {"use_sim_time": True} if spec.use_sim_time and not overrides.get("lockstep") else {}
    return {**extra, **overrides}


def node_command(spec: NodeSpec, overrides: dict[str, Any], *, python: str = sys.executable,
                 config_dir: Path = CONFIG_DIR, namespace: str = "/") -> list[str]:
    cmd = [python, "-m", spec.module, "--ros-args", "-r", f"__node:={spec.name}", *namespace_arguments(namespace)]
    pfile = params_file(spec, config_dir)
    if pfile is not None:
        cmd += ["--params-file", str(pfile)]
    for k, v in run_parameters(spec, overrides).items():
        cmd += ["-p", f"{k}:={param_literal(v)}"]
    return cmd


def start_overrides(spec: NodeSpec, overrides: dict[str, Any], opts: RunOptions) -> dict[str, Any]:
    """The overrides a node starts with: in real time sim_node starts held at HOLD_RTF (the
    mission clock must not run while the stack comes up) until :func:`release_simulator`."""
    if spec.name == "sim_node" and not opts.lockstep and opts.rtf > HOLD_RTF:
        return {**overrides, "rtf": HOLD_RTF}
    return overrides


def missing_modules(specs: Iterable[NodeSpec]) -> list[str]:
    """'name (module)' for every node whose module cannot be found."""
    out = []
    for s in specs:
        try:
            found = importlib.util.find_spec(s.module) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            out.append(f"{s.name} ({s.module})")
    return out


def git_describe(repo: Path = REPO) -> dict:
    """{'git_commit': sha or None, 'git_dirty': bool or None}."""
    try:
        sha = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=5).stdout.strip() or None
        dirty = None
        if sha:
            dirty = bool(subprocess.run(["git", "-C", str(repo), "status", "--porcelain", "-uno"],
                                        capture_output=True, text=True, timeout=5).stdout.strip())
        return {"git_commit": sha, "git_dirty": dirty}
    except (OSError, subprocess.SubprocessError):
        return {"git_commit": None, "git_dirty": None}


def child_env(domain_id: int, base: dict | None = None) -> dict:
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


# --------------------------------------------------------------------------------------------
# processes


class Child:
    """One node process: its own process group, output appended to its log file."""

    def __init__(self, spec: NodeSpec, cmd: list[str], env: dict, log_path: Path) -> None:
        self.spec, self.cmd, self.env, self.log_path = spec, cmd, env, log_path
        self.proc: subprocess.Popen | None = None
        self.restarts = 0
        self.pids: list[int] = []          # every pid this child has had (one per start)
        self._ps: list[psutil.Process] = []
        self.stopping = False

    @property
    def name(self) -> str:
        return self.spec.name

    def start(self) -> None:
        with open(self.log_path, "a") as log:
            log.write(f"=== {datetime.now().isoformat(timespec='seconds')} start #{len(self.pids) + 1}: "
                      f"{' '.join(self.cmd)}\n")
            log.flush()
            self.proc = subprocess.Popen(self.cmd, env=self.env, cwd=REPO, stdout=log,
                                         stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                         start_new_session=True)
        self.pids.append(self.proc.pid)
        try:
            self._ps.append(psutil.Process(self.proc.pid))
        except psutil.NoSuchProcess:
            pass

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def cpu_s(self) -> float | None:
        """CPU time (user + system) of the running process and its children so far [s]."""
        if not self.alive():
            return None
        try:
            t = psutil.Process(self.proc.pid).cpu_times()
            return round(t.user + t.system + t.children_user + t.children_system, 2)
        except psutil.Error:
            return None

    @property
    def returncode(self) -> int | None:
        return None if self.proc is None else self.proc.poll()

    def signal(self, sig: int) -> None:
        """Signal the whole process group (the node and anything it started)."""
        if self.proc is None:
            return
        try:
            os.killpg(self.proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def remember_descendants(self) -> None:
        """Note the current descendants so the orphan check can find them after the stop."""
        for p in list(self._ps):
            try:
                for c in p.children(recursive=True):
                    if all(c.pid != q.pid for q in self._ps):
                        self._ps.append(c)
            except psutil.NoSuchProcess:
                pass

    def leftovers(self) -> list[psutil.Process]:
        """Processes of this child (any start, any descendant, its process groups) still alive."""
        left = [p for p in self._ps if _running(p)]
        groups = set(self.pids)
        for p in psutil.process_iter():
            try:
                if p.pid != os.getpid() and os.getpgid(p.pid) in groups and all(p.pid != q.pid for q in left):
                    if _running(p):
                        left.append(p)
            except (ProcessLookupError, psutil.Error):
                pass
        return left

    def log_tail(self, n: int = 15) -> str:
        try:
            lines = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join("    " + ln for ln in lines[-n:])


def _running(p: psutil.Process) -> bool:
    try:
        return p.is_running() and p.status() != psutil.STATUS_ZOMBIE
    except psutil.Error:
        return False


def node_health(name: str, alive: bool, returncode: int | None, restarts: int, pid: int | None,
                cpu_s: float | None) -> Diagnostic:
    """One node's line of the orchestrator's /diagnostics: OK while running as started; WARN
    running after restarts; ERROR when not running."""
    values = (("pid", str(pid)), ("restarts", str(restarts)), ("cpu_s", "" if cpu_s is None else f"{cpu_s:.2f}"))
    if not alive:
        return Diagnostic(name, DiagnosticLevel.ERROR, f"not running (exit code {returncode})", values)
    if restarts:
        return Diagnostic(name, DiagnosticLevel.WARN, f"running, restarted {restarts} time(s)", values)
    return Diagnostic(name, DiagnosticLevel.OK, "running", values)


def stop_children(children: list[Child], say: Callable[[str], None], *, sigint_timeout_s: float = 10.0,
                  recorder_timeout_s: float = 20.0, sigterm_timeout_s: float = 4.0,
                  hurry: Callable[[], bool] = lambda: False,
                  idle: Callable[[], None] = lambda: time.sleep(0.05),
                  until: Callable[[float], float] = lambda share: math.inf) -> list[int]:
    """SIGINT in reverse start order (the recorder last, on its own), then SIGTERM, then SIGKILL.

    ``idle()`` runs while waiting (the orchestrator spins its ROS node there, so the last mission
    status before sim_node stops still arrives). ``until(share)``: the monotonic time by which a
    phase ends at the latest (STOP_SHARES; infinite until a stop signal arrives, then that share
    of the stop budget). Returns the pids that had to be killed by the final orphan sweep
    (normally empty)."""
    for c in children:
        c.stopping = True
        c.remember_descendants()
    others = [c for c in reversed(children) if c.name != RECORDER.name]
    groups = [others] + [[c for c in children if c.name == RECORDER.name]]
    for group in groups:
        live = [c for c in group if c.alive()]
        if not live:
            continue
        is_rec = group[0].name == RECORDER.name
        for sig, timeout in ((signal.SIGINT, recorder_timeout_s if is_rec else sigint_timeout_s),
                             (signal.SIGTERM, sigterm_timeout_s), (signal.SIGKILL, 5.0)):
            for c in live:
                if sig != signal.SIGINT:
                    say(f"{c.name} still running: sending {signal.Signals(sig).name}")
                c.signal(sig)
            deadline = time.monotonic() + timeout
            share = STOP_SHARES[("any", sig)] if sig == signal.SIGKILL else \
                STOP_SHARES[("recorder" if is_rec else "nodes", sig)]
            while (live and time.monotonic() < min(deadline, until(share))
                   and not (hurry() and sig != signal.SIGKILL)):
                live = [c for c in live if c.alive()]
                idle()
            live = [c for c in live if c.alive()]
            if not live:
                break
    killed = []
    for c in children:
        for p in c.leftovers():
            say(f"orphan of {c.name}: pid {p.pid} ({' '.join(_cmdline(p))[:80]}): SIGKILL")
            try:
                p.kill()
                p.wait(timeout=3)
            except psutil.Error:
                pass
            killed.append(p.pid)
        if c.proc is not None:
            try:
                c.proc.wait(timeout=1)
            except subprocess.TimeoutExpired:
                pass
    return killed


def _cmdline(p: psutil.Process) -> list[str]:
    try:
        return p.cmdline()
    except psutil.Error:
        return []


# --------------------------------------------------------------------------------------------
# the orchestrator's own ROS node (graph checks, clock and mission status)


def status_to_dict(msg) -> dict:
    return {f: getattr(msg, f) for f in ("state", "total", "collected", "lost", "remaining", "elapsed_s",
                                         "distance_travelled_m", "collisions", "reef_collisions",
                                         "obstacle_collisions", "min_clearance_reef_m",
                                         "min_clearance_obstacle_m", "final_target_reached")}


class Monitor:
    """An rclpy node in a private context on the run's domain (no rclpy signal handlers), in the
    stack's namespace: it sees only its own stack's nodes and topics."""

    def __init__(self, domain_id: int, *, lockstep: bool = False, namespace: str = "/") -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock
        from asv_common.node_main import lockstep_executor
        from asv_uav_msgs.msg import MissionStatus
        from asv_common import qos

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.namespace = namespace
        self.node = rclpy.create_node(MONITOR_NODE, namespace=namespace, context=self.context)
        # lockstep: /clock comes every physics step, as fast as the nodes allow
        self.executor = (lockstep_executor if lockstep else SingleThreadedExecutor)(context=self.context)
        self.executor.add_node(self.node)
        self.status: dict | None = None
        self.clock_s: float | None = None
        self.clock_first: tuple[float, float] | None = None    # (sim s, wall monotonic s)
        self.clock_last: tuple[float, float] | None = None
        self.clock_resets = 0
        self.node.create_subscription(Clock, qualify(namespace, "clock"), self._on_clock, qos.CLOCK)
        self.node.create_subscription(MissionStatus, "sim/mission_status", self._on_status, qos.STATE)
        from diagnostic_msgs.msg import DiagnosticArray
        self._diagnostics = self.node.create_publisher(DiagnosticArray, qualify(namespace, "diagnostics"), qos.STATE)
        self._stalled: tuple[int, float, list[str], float] | None = None   # (barrier, t [s], waiting, wall)
        if lockstep:
            from asv_common import lockstep as ls
            from asv_uav_msgs.msg import LockstepReady, LockstepTick
            self.node.create_subscription(LockstepTick, ls.STALLED_TOPIC, self._on_stalled, ls.READER_QOS)
            self._gate = (self.node.create_publisher(LockstepReady, ls.READY_TOPIC, ls.READY_QOS),
                          ls.gate_registration(LockstepReady, self.node.get_fully_qualified_name()))

    def publish_diagnostics(self, rows: Iterable[Diagnostic]) -> None:
        """/diagnostics (in the stack's namespace): one DiagnosticStatus per node ("run_all:
        <node>", hardware id the namespace), stamped with the sim time last seen."""
        from asv_common.diagnostics_ros import diagnostic_array
        from asv_common.timeutil import from_sec
        stamp = from_sec(self.clock_s if self.clock_s is not None and self.clock_s >= 0.0 else 0.0)
        self._diagnostics.publish(diagnostic_array(stamp, [
            dataclasses.replace(r, name=f"{MONITOR_NODE}: {r.name}", hardware_id=self.namespace) for r in rows]))

    def release_lockstep(self) -> None:
        """Register as the lockstep gate: sim_node starts once every participant registered too
        (transient local: a restarted sim_node gets it again)."""
        publisher, msg = self._gate
        publisher.publish(msg)

    def _on_stalled(self, msg) -> None:
        self._stalled = (int(msg.barrier), msg.stamp.sec + msg.stamp.nanosec * 1e-9, list(msg.due), time.monotonic())

    def lockstep_waiting(self) -> tuple[int, float, list[str]] | None:
        """(barrier, sim time, nodes it still waits for) of the simulator's last stall report, if
        it is recent (None: sim_node itself reports nothing)."""
        if self._stalled is None or time.monotonic() - self._stalled[3] > 5.0:
            return None
        return self._stalled[:3]

    def _on_clock(self, msg) -> None:
        t = msg.clock.sec + msg.clock.nanosec * 1e-9
        now = time.monotonic()
        if not math.isfinite(t):
            return
        if self.clock_last is not None and t < self.clock_last[0] - 1e-6:
            self.clock_resets += 1              # the simulator restarted
            self.clock_first = None
        if self.clock_first is None or t == self.clock_first[0]:
            self.clock_first = (t, now)         # from when sim time starts moving (start-up excluded)
        self.clock_last = (t, now)
        self.clock_s = t

    def _on_status(self, msg) -> None:
        self.status = status_to_dict(msg)

    def realtime_factor(self) -> float | None:
        if self.clock_first is None or self.clock_last is None:
            return None
        dw = self.clock_last[1] - self.clock_first[1]
        return (self.clock_last[0] - self.clock_first[0]) / dw if dw > 0.5 else None

    def set_parameters(self, node_name: str, values: dict[str, Any], timeout_s: float,
                       abort: Callable[[], bool] = lambda: False) -> str | None:
        """Set parameters of another node through its set_parameters service. None or a reason."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        service = qualify(self.namespace, f"{node_name}/set_parameters")
        client = self.node.create_client(SetParameters, service)
        try:
            deadline = time.monotonic() + timeout_s
            while not client.service_is_ready():
                if time.monotonic() > deadline or abort():
                    return f"{service} is not available"
                self.spin_once(0.05)
            req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                    for k, v in values.items()])
            future = client.call_async(req)
            while not future.done():
                if time.monotonic() > deadline or abort():
                    return f"{service} did not answer within {timeout_s:.0f} s"
                self.spin_once(0.05)
            bad = [r.reason for r in future.result().results if not r.successful]
            return "; ".join(bad) if bad else None
        finally:
            self.node.destroy_client(client)

    def unrecorded_topics(self, recorder: str = "recorder") -> list[str]:
        """Topics with a publisher of this stack (other than the recorder) that the recorder does
        not subscribe to."""
        try:
            recorded = {t for t, _ in self.node.get_subscriber_names_and_types_by_node(recorder, self.namespace)}
        except Exception:  # noqa: BLE001 - the recorder is not (yet) in the graph
            return ["(recorder not found)"]
        out = []
        for topic, _types in self.node.get_topic_names_and_types():
            if topic in recorded or topic in ("/rosout", "/parameter_events"):
                continue
            if any(i.node_namespace == self.namespace and i.node_name != MONITOR_NODE
                   for i in self.node.get_publishers_info_by_topic(topic)):
                out.append(topic)
        return out

    def node_up(self, name: str) -> bool:
        return any(n == name and ns == self.namespace for n, ns in self.node.get_node_names_and_namespaces())

    def spin_once(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)

    def close(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=2.0)   # default None waits forever (a run hung here once)
            self.node.destroy_node()
        finally:
            self._rclpy.try_shutdown(context=self.context)


def release_simulator(monitor: Monitor, *, lockstep: bool, rtf: float, start_timeout_s: float,
                      abort: Callable[[], bool] = lambda: False) -> tuple[str, str | None]:
    """Start the mission once the stack is up: real time, give sim_node the requested real-time
    factor (it starts held at HOLD_RTF, :func:`start_overrides`); lockstep, register as the gate
    (sim_node steps once every participant and the gate registered). Returns (what was done,
    None or the reason it failed). run_all.py and the launch file's mission_monitor both use it."""
    if lockstep:
        monitor.release_lockstep()
        return "the orchestrator registered (lockstep gate)", None
    what = f"rtf {HOLD_RTF} -> {rtf}"
    if rtf <= HOLD_RTF:
        return what, None
    return what, monitor.set_parameters("sim_node", {"rtf": float(rtf)}, start_timeout_s, abort=abort)


def wait_recorder(monitor: Monitor, timeout_s: float, abort: Callable[[], bool] = lambda: False) -> list[str]:
    """Wait up to timeout_s until the recorder subscribes to every topic the stack publishes;
    returns the topics it still misses."""
    deadline = time.monotonic() + timeout_s
    missing: list[str] = []
    while time.monotonic() < deadline and not abort():
        missing = monitor.unrecorded_topics()
        if not missing:
            return []
        monitor.spin_once(0.1)
    return missing


def final_outcome(status: dict | None) -> str | None:
    """"completed" or "timeout" once /sim/mission_status says the mission ended, else None."""
    if status and status["state"] in (summary_mod.STATE_COMPLETED, summary_mod.STATE_TIMEOUT):
        return "completed" if status["state"] == summary_mod.STATE_COMPLETED else "timeout"
    return None


# --------------------------------------------------------------------------------------------
# the run


class Run:
    def __init__(self, opts: RunOptions, scenario, domain_id: int, out: TextIO = sys.stdout,
                 err: TextIO = sys.stderr) -> None:
        self.opts, self.scenario, self.domain_id = opts, scenario, domain_id
        self.out, self.err = out, err
        self.logs_dir = opts.out_dir / "logs"
        self.logs_dir.mkdir(parents=True, exist_ok=True)
        self._log = open(self.logs_dir / "orchestrator.log", "a")
        self.children: list[Child] = []
        self.signals: list[int] = []
        self.monitor: Monitor | None = None
        self.wall_start = time.monotonic()
        self._last_progress = 0.0
        self._sim_run_cmd: list[str] | None = None
        self.released = False                      # the mission started (sim_node released)
        self.signal_at: float | None = None        # monotonic time of the first stop signal
        self.post_processing: dict[str, str] = {}  # what the stop budget cut (summary.json)
        self.startup_wall_s: float | None = None
        self.latency_rule = ("real time: compute takes wall time, i.e. rtf x that in sim time"
                             if not opts.lockstep else LOCKSTEP_LATENCY_RULE.format(latency=opts.planning_latency_s))

    # messages -------------------------------------------------------------------------------
    def say(self, msg: str) -> None:
        line = f"[run_all] {msg}"
        print(line, file=self.err, flush=True)
        self._log.write(f"{datetime.now().isoformat(timespec='seconds')} {msg}\n")
        self._log.flush()

    def _on_signal(self, signum, _frame) -> None:
        if self.signal_at is None:
            self.signal_at = time.monotonic()
        self.signals.append(signum)
        if len(self.signals) == 2:
            self.say("stopping, please wait (a third Ctrl-C kills the nodes at once)")

    def _hurry(self) -> bool:
        return len(self.signals) >= 3

    def _until(self, share: float) -> float:
        """The monotonic time by which share of the stop budget is used up (inf before a signal)."""
        return math.inf if self.signal_at is None else self.signal_at + share * self.opts.stop_budget_s

    @property
    def interrupted(self) -> bool:
        return bool(self.signals)

    # phases ---------------------------------------------------------------------------------
    def metadata_json(self) -> str:
        meta = {"scenario": self.opts.scenario_name, "scenario_path": str(self.opts.scenario_path),
                "namespace": self.opts.namespace,
                "seed": self.opts.seed, "domain_id": self.domain_id, "flags": self.opts.flags,
                "started": datetime.now().isoformat(timespec="seconds"), **git_describe()}
        return json.dumps(summary_mod.jsonable(meta), sort_keys=True)

    def _supervise(self, starting: Iterable[Child] = ()) -> str | None:
        """Restart children that exited (not those being started). Returns a failure or None.
        sim_node after the mission's start is not restarted: a new plant would start the world
        and its clock from zero and forget the collisions before it."""
        for c in self.children:
            if c in starting or c.alive() or c.stopping:
                continue
            rc = c.returncode
            if c.name == "sim_node" and self.released:
                return (f"sim_node exited (code {rc}) during the mission: a simulator cannot be restarted "
                        f"mid-mission (world and clock would start again from zero), so the run failed; the "
                        f"mission status before its exit is kept; last lines of {c.log_path}:\n{c.log_tail()}")
            if c.restarts >= self.opts.max_restarts:
                return (f"{c.name} exited (code {rc}) and was restarted {c.restarts} times already: giving up; "
                        f"last lines of {c.log_path}:\n{c.log_tail()}")
            c.restarts += 1
            self.say(f"{c.name} exited unexpectedly (code {rc}): restart {c.restarts}/{self.opts.max_restarts}")
            c.start()
        return None

    def _start_all(self, overrides: dict) -> None:
        """Start the recorder and the simulator (the MAVLink server the bridge dials) one by one,
        then every other node at once: their imports and DDS discovery overlap instead of adding
        up. None of them acts before the release (the simulator holds its clock until then), so
        their order does not matter."""
        env = child_env(self.domain_id)
        names = [s.name for s in self.opts.nodes]
        split = names.index("sim_node") + 1 if "sim_node" in names else 0
        first, rest = self.opts.nodes[:split], self.opts.nodes[split:]
        for group in [[spec] for spec in first] + [rest]:
            if group and not self.interrupted:
                self._start_group([self._spawn(spec, overrides.get(spec.name, {}), env) for spec in group])
        if self._sim_run_cmd is not None and not self.interrupted:
            self._release_sim()

    def _spawn(self, spec: NodeSpec, own: dict, env: dict) -> Child:
        cmd = node_command(spec, start_overrides(spec, own, self.opts), namespace=self.opts.namespace)
        if spec.name == "sim_node" and (self.opts.lockstep or self.opts.rtf > HOLD_RTF):
            # lockstep: the start waits for our registration; real time: what a restart after the release uses
            self._sim_run_cmd = node_command(spec, own, namespace=self.opts.namespace)
        child = Child(spec, cmd, env, self.logs_dir / f"{spec.name}.log")
        self.children.append(child)
        child.start()
        self.say(f"started {spec.name} (pid {child.proc.pid}), waiting for it in the ROS graph")
        return child

    def _start_group(self, group: list[Child]) -> None:
        """Wait until every child of ``group`` is in the ROS graph; StartError names the first that
        exited or did not appear within --start-timeout."""
        t0 = time.monotonic()
        waiting = list(group)
        while waiting and not self.interrupted:
            for child in list(waiting):
                if self.monitor.node_up(child.name):
                    waiting.remove(child)
                    self.say(f"{child.name} is up ({time.monotonic() - t0:.1f} s)")
                elif not child.alive():
                    raise StartError(f"{child.name} exited with code {child.returncode} before it came up; "
                                     f"last lines of {child.log_path}:\n{child.log_tail()}")
            if not waiting:
                break
            if time.monotonic() - t0 > self.opts.start_timeout_s:
                late = waiting[0]
                raise StartError(f"{late.name} did not appear in the ROS graph within "
                                 f"{self.opts.start_timeout_s:.0f} s; last lines of {late.log_path}:\n"
                                 f"{late.log_tail()}")
            failure = self._supervise(starting=group)
            if failure:
                raise StartError(failure)
            self.monitor.spin_once(0.1)

    def _release_sim(self) -> None:
        """Start the mission (:func:`release_simulator`), the recorder subscribed first in lockstep."""
        sim = next(c for c in self.children if c.name == "sim_node")
        if self.opts.lockstep:
            self._wait_recorder()
        what, reason = release_simulator(self.monitor, lockstep=self.opts.lockstep, rtf=self.opts.rtf,
                                         start_timeout_s=self.opts.start_timeout_s, abort=lambda: self.interrupted)
        if reason is not None and not self.interrupted:
            raise StartError(f"could not release sim_node ({what}): {reason}")
        sim.cmd = self._sim_run_cmd
        self.released = True
        self.monitor.clock_first = None          # the achieved rtf is measured from here
        t = self.monitor.clock_s
        self.say(f"simulator released: {what} at sim t = " + (f"{t:.2f} s" if t is not None else "?"))

    def _wait_recorder(self, timeout_s: float = 5.0) -> None:
        """Before a lockstep mission (it runs many times faster than real time), let the recorder
        subscribe to every topic the stack publishes."""
        if not self.opts.record:
            return
        missing = wait_recorder(self.monitor, timeout_s, abort=lambda: self.interrupted)
        if missing:
            self.say(f"the recorder has not subscribed to {', '.join(missing[:5])} yet: starting anyway")

    def _progress(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_progress < PROGRESS_PERIOD_S:
            return
        self._last_progress = now
        m, st = self.monitor, self.monitor.status
        rtf = m.realtime_factor()
        restarts = sum(c.restarts for c in self.children)
        sim = f"{m.clock_s:7.1f}" if m.clock_s is not None else "      -"
        if st:
            mission = (f"collected {st['collected']}/{st['total']}  lost {st['lost']}  "
                       f"collisions {st['collisions']}  state {summary_mod.STATE_NAMES.get(st['state'], st['state'])}")
        else:
            mission = "no mission status yet"
        rtf_txt = f"{rtf:4.1f}x" if rtf is not None else "    -"
        m.publish_diagnostics(node_health(c.name, c.alive(), c.returncode, c.restarts, c.proc.pid if c.proc else None,
                                          c.cpu_s()) for c in self.children)
        print(f"[run_all] sim {sim} s / {self.opts.timeout_s:.0f}  rtf {rtf_txt}  {mission}  restarts {restarts}",
              file=self.out, flush=True)

    def _watch(self) -> tuple[str, str | None]:
        """Supervise until the run ends. Returns (outcome, failure message)."""
        timeout_seen_at = None
        while True:
            self.monitor.spin_once(0.1)
            if self.interrupted:
                return "interrupted", None
            failure = self._supervise()
            if failure:
                return "failed", failure
            outcome = final_outcome(self.monitor.status)
            if outcome is not None:
                # the recorder receives the final status on its own subscription: stopping at once
                # could leave it out of the bag while the summary has it
                until = time.monotonic() + RECORD_GRACE_WALL_S
                while time.monotonic() < until and not self.interrupted:
                    self.monitor.spin_once(0.05)
                return outcome, None
            stall = self._lockstep_stall()
            if stall:
                return "failed", stall
            clock = self.monitor.clock_s
            if clock is not None and clock > self.opts.timeout_s:
                if timeout_seen_at is None:
                    timeout_seen_at = time.monotonic()
                elif time.monotonic() - timeout_seen_at > TIMEOUT_GRACE_WALL_S:
                    return "timeout", None
            self._progress()

    def _lockstep_stall(self) -> str | None:
        """Lockstep: the failure when sim time has not advanced for --lockstep-grace wall seconds."""
        m = self.monitor
        if not self.opts.lockstep or m.clock_last is None or m.clock_first is None:
            return None
        stalled = time.monotonic() - m.clock_last[1]
        if stalled < self.opts.lockstep_grace_s:
            return None
        waiting = m.lockstep_waiting()
        who = (f"barrier {waiting[0]} at t = {waiting[1]:.2f} s waits for {', '.join(waiting[2])}"
               if waiting and waiting[2] else "sim_node does not step (and reports nothing)")
        logs = [c for c in self.children if waiting and self.opts.fqn(c.spec.name) in waiting[2]]
        tail = "".join(f"; last lines of {c.log_path}:\n{c.log_tail(8)}" for c in logs)
        return (f"lockstep: sim time stuck at {m.clock_s:.2f} s for {stalled:.0f} s wall: {who}{tail}")

    def execute(self) -> int:
        """The whole run; always stops every child and writes the summary."""
        old = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
        try:
            outcome, failure, nodes_started = self._run()
            self.node_cpu_s = {c.name: c.cpu_s() for c in self.children}
            idle = (lambda: self.monitor.spin_once(0.05)) if self.monitor is not None else (lambda: time.sleep(0.05))
            killed = stop_children(self.children, self.say, hurry=self._hurry, idle=idle, until=self._until)
            if self.monitor is not None:
                self.monitor.close()
            return self._finish(outcome, failure, nodes_started, killed)
        finally:
            stop_children(self.children, self.say, hurry=lambda: True)   # no-op unless something raised
            for s, h in old.items():
                signal.signal(s, h)

    def _run(self) -> tuple[str, str | None, list[str]]:
        outcome, failure = "failed", None
        try:
            pace = (("lockstep, rtf cap " + (f"{self.opts.rtf}" if self.opts.rtf > 0 else "none"))
                    if self.opts.lockstep else f"rtf {self.opts.rtf}")
            self.say(f"scenario {self.opts.scenario_name} ({self.opts.scenario_path}), seed {self.opts.seed}, "
                     f"{pace}, timeout {self.opts.timeout_s:.0f} sim s, domain {self.domain_id}, namespace {self.opts.namespace}, "
                     f"out {self.opts.out_dir}")
            self.monitor = Monitor(self.domain_id, lockstep=self.opts.lockstep, namespace=self.opts.namespace)
            overrides = node_overrides(self.scenario, self.opts, self.metadata_json())
            if self.opts.viewer:
                from .rerun_node import viewer_url
                v = overrides[VIEWER.name]
                self.say(f"--viewer: open {viewer_url(v['web_port'], v['grpc_port'])} in a browser (served on "
                         f"127.0.0.1 only; from another machine: ssh -L {v['web_port']}:127.0.0.1:{v['web_port']} "
                         f"-L {v['grpc_port']}:127.0.0.1:{v['grpc_port']} <this host>); after the run: "
                         f"rerun {self.opts.out_dir / 'recording.rrd'}")
            try:
                self._start_all(overrides)
                if self.interrupted:
                    outcome = "interrupted"
                else:
                    self.startup_wall_s = time.monotonic() - self.wall_start
                    self.say(f"all {len(self.children)} nodes up after {self.startup_wall_s:.1f} s: "
                             + ", ".join(c.name for c in self.children))
                    outcome, failure = self._watch()
            except StartError as exc:
                outcome, failure = ("interrupted", None) if self.interrupted else ("failed", str(exc))
            if failure:
                self.say(f"FAILED: {failure}")
            self.say(f"run ended: {outcome}; stopping {len(self.children)} node(s)")
            if self.monitor.clock_s is not None:
                self._progress(force=True)
        except Exception as exc:  # noqa: BLE001 - any crash still stops the children and writes a summary
            outcome, failure = "failed", f"orchestrator error: {type(exc).__name__}: {exc}"
            self.say(failure)
        return outcome, failure, [c.name for c in self.children]

    def _finish(self, outcome: str, failure: str | None, nodes_started: list[str], killed: list[int]) -> int:
        m = self.monitor
        run_info = {
            "scenario": self.opts.scenario_name, "scenario_path": str(self.opts.scenario_path),
            "seed": self.opts.seed, "predict": self.opts.predict, "planner": self.opts.planner,
            "rtf_requested": self.opts.rtf, "timeout_s": self.opts.timeout_s, "domain_id": self.domain_id,
            "lockstep": self.opts.lockstep, "latency_rule": self.latency_rule,
            "mavlink_port": self.opts.mavlink_port, "namespace": self.opts.namespace, "out_dir": str(self.opts.out_dir),
            "logs_dir": str(self.logs_dir), "bag": str(self.opts.out_dir / "bag") if self.opts.record else None,
            "node_pids": {c.name: c.pids for c in self.children}, "orphans_killed": killed,
            "sim_clock_resets": m.clock_resets if m else 0, "startup_wall_s": self.startup_wall_s,
            "node_cpu_s": getattr(self, "node_cpu_s", {}),
        }
        s = summary_mod.build_summary(
            run=run_info, outcome=outcome, status=m.status if m else None,
            sim_duration_s=m.clock_s if m else None, wall_duration_s=time.monotonic() - self.wall_start,
            realtime_factor_achieved=m.realtime_factor() if m else None,
            node_restarts={c.name: c.restarts for c in self.children}, nodes_started=nodes_started,
            failure=failure)
        self._merge_evaluation(s)
        if self.post_processing:
            s["post_processing"] = dict(self.post_processing)
        path = summary_mod.write_summary(self.opts.out_dir / "summary.json", s)
        print(summary_mod.format_table(s), file=self.out, flush=True)
        self.say(f"summary: {path}")
        self._log.close()
        if outcome == "interrupted":
            return 128 + (self.signals[0] if self.signals else signal.SIGINT)
        return EXIT_OK if s["success"] else EXIT_FAIL

    def _merge_evaluation(self, s: dict) -> None:
        """asv_bringup.evaluation.mission_metrics(OUT) (it reads OUT/bag), when both exist, in a child
        process the stop budget can cut: skipped when the budget is already used up, killed when it
        runs out (post_processing in the summary says which)."""
        if importlib.util.find_spec("asv_bringup.evaluation") is None or not self.opts.record:
            return
        metrics = self._run_evaluation(s)
        if metrics is None:
            return
        conflicts = summary_mod.merge_metrics(s, summary_mod.jsonable(dict(metrics)))
        if conflicts:
            self.say(f"evaluation metrics {conflicts} disagree with the last /sim/mission_status: "
                     "kept the mission status values")

    def _evaluation_end(self) -> float:
        return self._until(1.0) - SUMMARY_RESERVE_S

    def _run_evaluation(self, s: dict) -> dict | None:
        budget = f"--stop-budget {self.opts.stop_budget_s:.0f} s from the stop signal"
        if time.monotonic() >= self._evaluation_end():
            self.post_processing["evaluation"] = f"skipped: no time left ({budget})"
            self.say(f"evaluation skipped: {budget} used up")
            return None
        cmd = [sys.executable, "-m", "asv_bringup.evaluation", str(self.opts.out_dir)]
        t0 = time.monotonic()
        with open(self.logs_dir / "evaluation.log", "w") as err:
            proc = subprocess.Popen(cmd, cwd=REPO, env=child_env(self.domain_id), stdout=subprocess.PIPE,
                                    stderr=err, stdin=subprocess.DEVNULL, start_new_session=True)
            try:
                out, _ = _communicate_until(proc, self._evaluation_end)
            except subprocess.TimeoutExpired:
                _kill_group(proc)
                self.post_processing["evaluation"] = (f"cut after {time.monotonic() - t0:.1f} s ({budget}): "
                                                      "no evaluation metrics, recording.rrd or plots")
                self.say(f"evaluation cut: {self.post_processing['evaluation']}")
                return None
        if proc.returncode != 0:
            s["evaluation_error"] = f"exit {proc.returncode}; see {self.logs_dir / 'evaluation.log'}"
            self.say(f"evaluation.mission_metrics failed: {s['evaluation_error']}")
            return None
        try:
            return json.loads(out)
        except json.JSONDecodeError as exc:
            s["evaluation_error"] = f"unreadable metrics: {exc}"
            return None


def _communicate_until(proc: subprocess.Popen, end: Callable[[], float]) -> tuple[bytes, bytes]:
    """proc.communicate() in short slices until it is done or end() (re-read: a signal may move
    it closer) has passed (then TimeoutExpired)."""
    while True:
        left = end() - time.monotonic()
        if left <= 0.0:
            raise subprocess.TimeoutExpired(proc.args, 0.0)
        try:
            return proc.communicate(timeout=min(left, 0.2))
        except subprocess.TimeoutExpired:
            continue


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=5)


# --------------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    # `kill -USR1 <pid>` prints every thread's stack to stderr: a hung run can be diagnosed
    # (bench/missions.py does it before stopping a run that overran its wall budget)
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    parser = build_parser()
    ns = parser.parse_args(argv)
    if ns.list_scenarios:
        from asv_world.scenario import list_scenarios
        rows = list_scenarios()
        width = max((len(n) for n, _ in rows), default=0)
        for name, desc in rows:
            print(f"{name.ljust(width)}  {desc}")
        return EXIT_OK
    try:
        opts, scenario = resolve_options(ns)
    except UsageError as exc:
        print(f"run_all.py: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    missing = missing_modules(opts.nodes)
    if missing:
        print(f"run_all.py: error: node module(s) not found: {', '.join(missing)} "
              f"(start a subset with --nodes)", file=sys.stderr)
        return EXIT_FAIL
    lease = None
    try:
        if opts.domain_id is None:
            lease = acquire_domain()
            domain_id = lease.domain_id
        else:
            domain_id = opts.domain_id          # the caller's choice, used as given
        os.environ["ROS_DOMAIN_ID"] = str(domain_id)
        return Run(opts, scenario, domain_id).execute()
    finally:
        if lease is not None:
            lease.release()


if __name__ == "__main__":
    sys.exit(main())
