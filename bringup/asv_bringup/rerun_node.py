"""Live rerun logger node (``python -m asv_bringup.rerun_node``, node name ``rerun_viewer``).

Subscribes to every topic of :data:`asv_bringup.viz.TOPIC_TYPES` and logs them through the same
:class:`asv_bringup.viz.RerunLogger` the offline bag conversion uses, on the ``sim_time``
timeline (the node's sim clock at reception). Callbacks validate and queue; a steady timer logs
the queue every ``log_period_s``.

Sinks (any combination):

- ``serve: true`` starts the rerun CLI as ``rerun --serve-web --bind 127.0.0.1 --port <grpc_port>
  --web-viewer-port <web_port>`` (a gRPC server and the web viewer, loopback only: the Python
  SDK's own serve_grpc/serve_web_viewer listen on every interface) and streams to it; the node
  logs the URL to open, :func:`viewer_url`. On a remote headless machine forward both ports
  (``ssh -L 9090:127.0.0.1:9090 -L 9876:127.0.0.1:9876 host``) and open the URL locally;
- ``connect_url``: stream to a running viewer or server (``rerun+http://127.0.0.1:9876/proxy``,
  e.g. a native ``rerun`` started by hand);
- ``save_path``: also write an .rrd file.
"""
from __future__ import annotations

import collections
import math
import shutil
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from asv_bringup import viz
from asv_bringup.bag import import_message_type
from asv_common import qos as named_qos
from asv_common.node_main import run_node
from asv_common.params import SettingsBinding, require, spec
from asv_common.validate import RejectCounter, check_stamp

NODE_NAME = "rerun_viewer"


@dataclass(frozen=True)
class RerunNodeSettings:
    serve: bool = field(default=False, metadata=spec(
        "start a rerun gRPC server + web viewer bound to 127.0.0.1 (the rerun CLI) and stream to it",
        read_only=True))
    grpc_port: int = field(default=9876, metadata=spec("gRPC port of the served viewer", 1, 65535, read_only=True))
    web_port: int = field(default=9090, metadata=spec("HTTP port of the served web viewer", 1, 65535,
                                                      read_only=True))
    connect_url: str = field(default="", metadata=spec(
        "stream to this rerun gRPC server (rerun+http://127.0.0.1:PORT/proxy); empty: none", read_only=True))
    save_path: str = field(default="", metadata=spec("also write the recording to this .rrd file; empty: no file",
                                                     read_only=True))
    scenario_path: str = field(default="", metadata=spec(
        "scenario YAML for the static map layers (reefs, start, targets); empty: from /uav/water_map only",
        read_only=True))
    recording_name: str = field(default="live", metadata=spec("name shown in the viewer", read_only=True))
    log_period_s: float = field(default=0.1, metadata=spec("period of the logging timer [wall s]", 0.01, 10.0))
    queue_depth: int = field(default=5000, metadata=spec("most queued messages (oldest dropped beyond)", 10, 10**6,
                                                         read_only=True))
    max_rate_hz: float = field(default=10.0, metadata=spec(
        "most messages per sim second logged on each high-rate topic (viz.HIGH_RATE_TOPICS); 0: all",
        0.0, 1000.0, read_only=True))
    max_future_s: float = field(default=2.0, metadata=spec("reject header stamps further in the future [s]",
                                                           0.0, 3600.0))

    def __post_init__(self) -> None:
        require(self.serve or bool(self.connect_url.strip()) or bool(self.save_path.strip()), "serve",
                "no sink: set serve, connect_url or save_path")
        require(not (self.serve and self.connect_url.strip()), "connect_url", "give either serve or connect_url")
        require(not self.connect_url or self.connect_url.startswith(("rerun://", "rerun+http://", "rerun+https://")),
                "connect_url", f"must start with rerun+http:// (or rerun://, rerun+https://), got {self.connect_url!r}")
        require(self.grpc_port != self.web_port, "web_port", "must differ from grpc_port")
        require(math.isfinite(self.log_period_s) and self.log_period_s > 0.0, "log_period_s", "must be > 0")
        require(self.queue_depth >= 10, "queue_depth", "must be >= 10")
        require(math.isfinite(self.max_future_s) and self.max_future_s >= 0.0, "max_future_s", "must be >= 0")
        require(math.isfinite(self.max_rate_hz) and self.max_rate_hz >= 0.0, "max_rate_hz", "must be >= 0")


def grpc_url(port: int) -> str:
    return f"rerun+http://127.0.0.1:{port}/proxy"


def viewer_url(web_port: int, grpc_port: int) -> str:
    """The web viewer URL that opens the live stream."""
    return f"http://127.0.0.1:{web_port}/?url={quote(grpc_url(grpc_port), safe='')}"


def _port_free(port: int) -> bool:
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        try:
            sock.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _any_free_port() -> int:
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def viewer_parameters(scenario_path: str, recording_name: str, grpc_port: int = 9876,
                      web_port: int = 9090) -> dict:
    """The node's parameters for ``run_all.py --viewer``: serve on the given ports, or on free ones
    when they are taken (another run's viewer)."""
    grpc = grpc_port if _port_free(grpc_port) else _any_free_port()
    web = web_port if _port_free(web_port) and web_port != grpc else _any_free_port()
    return {"serve": True, "grpc_port": grpc, "web_port": web, "scenario_path": str(scenario_path),
            "recording_name": recording_name}


def rerun_cli() -> str:
    """Path of the rerun CLI binary itself (the wheel's ``rerun_cli/rerun``; the ``rerun`` script
    on PATH is a Python wrapper whose child would outlive a terminate())."""
    try:
        import rerun_cli as pkg
        exe = Path(pkg.__file__).with_name("rerun")
        if exe.is_file():
            return str(exe)
    except ImportError:
        pass
    found = shutil.which("rerun")
    if found is None:
        raise RuntimeError("the rerun CLI is not installed (it comes with rerun-sdk)")
    return found


def serve_command(grpc_port: int, web_port: int) -> list[str]:
    return [rerun_cli(), "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc_port),
            "--web-viewer-port", str(web_port)]


def _header_of(msg):
    if hasattr(msg, "header"):
        return msg.header
    markers = getattr(msg, "markers", None)                  # MarkerArray: the first marker's header
    return markers[0].header if markers else None


class RerunNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self._binding = SettingsBinding(self, RerunNodeSettings)
        s = self._binding.settings
        self._rejects = RejectCounter(self.get_logger(), NODE_NAME)
        self._server: subprocess.Popen | None = None
        import rerun as rr
        scenario = None
        if s.scenario_path:
            from asv_world.scenario import load_scenario
            scenario = load_scenario(s.scenario_path)
        self.rec = rr.RecordingStream(viz.APPLICATION_ID)
        sinks = []
        url = s.connect_url.strip()
        if s.serve:
            # in the node's process group (a kill of the group reaches it) but deaf to the group's
            # Ctrl-C / SIGINT: it must outlive the node's last flush; destroy_node terminates it
            self._server = subprocess.Popen(serve_command(s.grpc_port, s.web_port), stdin=subprocess.DEVNULL,
                                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
            url = grpc_url(s.grpc_port)
            self.get_logger().info(f"rerun web viewer: open {viewer_url(s.web_port, s.grpc_port)} "
                                   f"(gRPC {url}; both bound to 127.0.0.1)")
        if url:
            sinks.append(rr.GrpcSink(url))
        if s.save_path:
            Path(s.save_path).parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(s.save_path))
        self.rec.set_sinks(*sinks, default_blueprint=viz.blueprint())
        self.rec.send_recording_name(s.recording_name)
        self._viz = viz.RerunLogger(self.rec, scenario=scenario)
        self._queue: collections.deque = collections.deque(maxlen=s.queue_depth)
        self._rate = viz.RateLimit(s.max_rate_hz or None)
        for topic, type_name in viz.TOPIC_TYPES.items():
            profile = getattr(named_qos, viz.TOPIC_QOS.get(topic, "STATE"))
            self.create_subscription(import_message_type(type_name), topic,
                                     lambda msg, t=topic: self._on_message(t, msg), profile)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(s.log_period_s, self._log_queue, clock=steady)
        self.get_logger().info(f"logging {len(viz.TOPIC_TYPES)} topics to rerun "
                               f"({', '.join(type(k).__name__ for k in sinks)})")

    def _on_message(self, topic: str, msg) -> None:
        now_ns = self.get_clock().now().nanoseconds
        if not self._rate.allow(topic, now_ns):
            return
        now = now_ns * 1e-9
        header = _header_of(msg)
        if header is not None:
            reason = check_stamp(header.stamp, now, max_future_s=self._binding.settings.max_future_s)
            if reason is None and not header.frame_id:
                reason = "empty frame_id"
            if reason:
                self._rejects.reject(topic, reason)
                return
        self._queue.append((topic, now, msg))

    def _log_queue(self) -> None:
        q = self._queue
        while q:
            topic, t, msg = q.popleft()
            try:
                self._viz.log(topic, msg, t)
            except (ValueError, TypeError, IndexError) as exc:   # a malformed message: count, go on
                self._rejects.reject(topic, f"cannot log: {exc}")

    def destroy_node(self):
        try:
            self._log_queue()
            self.rec.flush()
            self.rec.disconnect()             # finishes the .rrd file (footer)
        except Exception as exc:  # noqa: BLE001 - a viewer gone first must not fail the shutdown
            self.get_logger().warning(f"rerun: could not flush the last data: {exc}")
        finally:
            if self._server is not None and self._server.poll() is None:
                self._server.terminate()
                try:
                    self._server.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    self._server.kill()
            super().destroy_node()


def main(args=None) -> None:
    try:
        run_node(lambda: RerunNode(), args)
    except (RuntimeError, ValueError, OSError) as exc:
        import rclpy.logging
        rclpy.logging.get_logger(NODE_NAME).fatal(str(exc))
        sys.exit(2)


if __name__ == "__main__":
    main()
