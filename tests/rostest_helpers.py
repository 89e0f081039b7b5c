"""Helpers for integration tests: node processes on a private domain, waiting with timeouts.

Never sleep a fixed time: wait for a condition with `RosHarness.wait_for` (it spins the test node
while waiting) or for a process with its own timeout.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import rclpy
from rclpy.executors import SingleThreadedExecutor

REPO = Path(__file__).resolve().parents[1]


def node_env(domain_id: int) -> dict:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


class NodeProcess:
    """A node started as its own OS process (python -m module --ros-args ...)."""

    def __init__(self, module: str, domain_id: int, *, params: dict | None = None,
                 params_file: str | Path | None = None, name: str | None = None,
                 log_dir: Path | None = None, extra_args: list[str] | None = None,
                 remaps: dict[str, str] | None = None) -> None:
        cmd = [sys.executable, "-m", module, *(extra_args or []), "--ros-args"]
        if name:
            cmd += ["-r", f"__node:={name}"]
        for src, dst in (remaps or {}).items():
            cmd += ["-r", f"{src}:={dst}"]
        if params_file:
            cmd += ["--params-file", str(params_file)]
        for k, v in (params or {}).items():
            cmd += ["-p", f"{k}:={_param_literal(v)}"]
        self.cmd = cmd
        self.log_path = (log_dir or Path("/tmp")) / f"{(name or module).replace('.', '_')}-{os.getpid()}-{domain_id}.log"
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(cmd, env=node_env(domain_id), stdout=self._log,
                                     stderr=subprocess.STDOUT, cwd=REPO, start_new_session=True)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def stop(self, timeout: float = 10.0) -> int | None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGINT)
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=timeout)
            except ProcessLookupError:
                pass
        self._log.close()
        return self.proc.returncode


def _param_literal(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(_param_literal(x) for x in v) + "]"
    if isinstance(v, str):
        return v
    return repr(v)


class RosHarness:
    """An rclpy context on a private domain, a test node in it, and started node processes."""

    def __init__(self, domain_id: int, executor_factory=SingleThreadedExecutor) -> None:
        self.domain_id = domain_id
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = executor_factory(context=self.context)
        self.node = rclpy.create_node("test_harness", context=self.context)
        self.executor.add_node(self.node)
        self.processes: list[NodeProcess] = []

    def start(self, module: str, **kw) -> NodeProcess:
        p = NodeProcess(module, self.domain_id, **kw)
        self.processes.append(p)
        return p

    def spin_once(self, timeout_s: float = 0.05) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)

    def wait_for(self, cond: Callable[[], bool], timeout_s: float, what: str = "condition") -> None:
        """Spin until cond() is true; fail with the node logs after timeout_s (wall) seconds."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.spin_once(0.05)
            if cond():
                return
            for p in self.processes:
                if not p.alive():
                    raise AssertionError(f"process {p.cmd} died (rc={p.proc.returncode}) while waiting "
                                         f"for {what}:\n{p.log()[-4000:]}")
        logs = "\n".join(f"--- {p.cmd[2]} ---\n{p.log()[-3000:]}" for p in self.processes)
        raise AssertionError(f"timed out after {timeout_s} s waiting for {what}\n{logs}")

    def close(self) -> None:
        for p in reversed(self.processes):
            p.stop()
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
