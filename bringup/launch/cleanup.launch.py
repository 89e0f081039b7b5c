"""The cleaning mission as a ROS 2 launch file: the same graph as ``python3 bringup/run_all.py``.

    ros2 launch asv_bringup cleanup.launch.py scenario:=static seed:=3 [predict:=field]
        [planner:=improved] [rtf:=2.0] [record:=true] [namespace:=/asv2] [lockstep:=false]
        [out:=DIR] [timeout:=S]

Every node, its parameter file (share/asv_bringup/config/<node>.yaml) and the parameters the
orchestrator passes come from asv_bringup.orchestrator (resolve_options, node_overrides): one
definition of the graph for both. mission_monitor starts the mission once every node is up
(run_all.py's release) and ends the launch when the mission ends. Nodes run from the installed
packages (``lib/<package>/<executable>``); where a package is not installed (the source tree),
as ``python -m <module>``. run_all.py stays the main command: it also restarts crashed nodes,
writes OUT/summary.json and the evaluation; here the bag goes to OUT/bag (record:=true).
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGUMENTS = (
    ("scenario", "uniform_0p10", "scenario name (share/asv_bringup/scenarios), YAML path or random:SEED"),
    ("seed", "0", "random seed of every node"),
    ("predict", "field", "drift prediction mode: none, uniform, field"),
    ("planner", "improved", "global planner variant: rrt_star, improved"),
    ("rtf", "", "real-time factor of the simulator (empty: run_all.py's default; lockstep: the cap)"),
    ("record", "true", "record every topic into OUT/bag"),
    ("namespace", "/", "ROS namespace of the whole stack (e.g. /asv2)"),
    ("lockstep", "false", "lockstep time (the same seed gives the same mission on any machine load)"),
    ("out", "", "output directory (empty: runs/<stamp>-<scenario> in the working directory)"),
    ("timeout", "", "mission timeout in sim seconds (empty: the scenario's)"),
    # launch's own: wall seconds from SIGINT to SIGTERM at the end (run_all.py waits 10 s, the recorder 20 s)
    ("sigterm_timeout", "20", "wall seconds a node may take to stop after SIGINT"),
)


def _true(text: str) -> bool:
    return text.strip().lower() in ("1", "true", "yes", "on")


def run_all_argv(value) -> list[str]:
    """The launch arguments as run_all.py flags."""
    argv = ["--scenario", value("scenario"), "--seed", value("seed"), "--predict", value("predict"),
            "--planner", value("planner"), "--namespace", value("namespace")]
    for flag, name in (("--rtf", "rtf"), ("--out", "out"), ("--timeout", "timeout")):
        if value(name).strip():
            argv += [flag, value(name)]
    if not _true(value("record")):
        argv.append("--no-record")
    if _true(value("lockstep")):
        argv.append("--lockstep")
    return argv


def _installed(spec) -> bool:
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    except ImportError:
        return False
    try:
        prefix = get_package_prefix(spec.package)
    except PackageNotFoundError:
        return False
    return os.access(os.path.join(prefix, "lib", spec.package, spec.console_script), os.X_OK)


def _node(spec, parameters: list, namespace: str, remappings: list, arguments: list[str] | None = None) -> Node:
    where = ({"package": spec.package, "executable": spec.console_script} if _installed(spec)
             else {"executable": sys.executable, "arguments": ["-m", spec.module]})
    if arguments:
        where["arguments"] = where.get("arguments", []) + arguments
    return Node(name=spec.name, namespace=namespace, parameters=parameters, remappings=remappings,
                output="log", emulate_tty=False, **where)


def _graph(context):
    from asv_bringup import orchestrator as orch

    def value(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    ns = orch.build_parser().parse_args(run_all_argv(value))
    opts, scenario = orch.resolve_options(ns)
    if opts.record:
        opts.out_dir.mkdir(parents=True, exist_ok=True)
    meta = json.dumps({"scenario": opts.scenario_name, "scenario_path": str(opts.scenario_path),
                       "namespace": opts.namespace, "seed": opts.seed, "launch": run_all_argv(value)}, sort_keys=True)
    overrides = orch.node_overrides(scenario, opts, meta)
    remappings = orch.stack_remappings(opts.namespace)
    actions = [LogInfo(msg=f"cleanup: scenario {opts.scenario_name}, seed {opts.seed}, namespace {opts.namespace}, "
                           f"MAVLink 127.0.0.1:{opts.mavlink_port}" + (f", bag {opts.out_dir / 'bag'}" if opts.record else ""))]
    for spec in opts.nodes:
        own = orch.start_overrides(spec, overrides.get(spec.name, {}), opts)
        pfile = orch.params_file(spec)
        params = ([str(pfile)] if pfile is not None else []) + [orch.run_parameters(spec, own)]
        actions.append(_node(spec, params, opts.namespace, remappings))
    monitor_args = ["--nodes", ",".join(s.name for s in opts.nodes), "--namespace", opts.namespace,
                    "--rtf", str(opts.rtf), "--timeout", str(opts.timeout_s)]
    monitor_args += (["--lockstep"] if opts.lockstep else []) + (["--record"] if opts.record else [])
    monitor_spec = orch.NodeSpec("mission_monitor", "asv_bringup.mission_monitor", use_sim_time=False)
    if _installed(monitor_spec):
        monitor = Node(package="asv_bringup", executable="mission_monitor", arguments=monitor_args, output="screen")
    else:
        monitor = Node(executable=sys.executable, arguments=["-m", monitor_spec.module, *monitor_args], output="screen")
    actions += [monitor, RegisterEventHandler(OnProcessExit(
        target_action=monitor, on_exit=[EmitEvent(event=Shutdown(reason="the mission ended"))]))]
    return actions


def generate_launch_description() -> LaunchDescription:
    here = Path(__file__).resolve()
    source_tree = here.parents[1]                           # bringup/ of the source tree, when run from it
    if (source_tree / "asv_bringup").is_dir() and str(source_tree) not in sys.path:
        sys.path.insert(0, str(source_tree))
    return LaunchDescription([*(DeclareLaunchArgument(n, default_value=d, description=h) for n, d, h in ARGUMENTS),
                              OpaqueFunction(function=_graph)])
