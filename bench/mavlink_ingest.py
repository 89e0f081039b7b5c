#!/usr/bin/env python3
"""The autopilot's poll under a flood: Autopilot.poll's CPU time per sim tick while clients flood it.

One Autopilot on 127.0.0.1, polled at the sim's 20 Hz tick with a simulated clock; a ground
station (sysid 255) sends its HEARTBEAT each sim second and counts what it gets; flooders write as
fast as the kernel takes it: random junk, or valid frames (HEARTBEATs and COMMAND_LONGs), and
idle sockets sit on their slots. Reports the poll's CPU time (time.thread_time of the polling
thread, so the flooders' threads do not count: medians, p99, max over the ticks) and the ground
station's HEARTBEAT and position rates in sim Hz. Goal: p99 < 50 ms, heartbeats >= 0.8 Hz,
position >= 5 Hz.

    python3 bench/mavlink_ingest.py [--seconds SIM_S] [--idle N] [--json PATH]
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bringup"))
import bootstrap  # noqa: E402

bootstrap.enter()

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import select  # noqa: E402
import socket  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mavutil.set_dialect("ardupilotmega")
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from asv_sim.autopilot import Autopilot, AutopilotSettings, AutopilotTelemetry  # noqa: E402

GOAL_P99_MS = 50.0
DT_S = 0.05


def junk_source(seed: int) -> bytes:
    return np.random.default_rng(seed).integers(0, 256, 1 << 16, dtype=np.uint8).tobytes()


def frame_source(seed: int) -> bytes:
    enc = mav.MAVLink(None, srcSystem=77, srcComponent=1)
    out = bytearray()
    while len(out) < 1 << 16:
        out += enc.heartbeat_encode(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(enc)
        out += enc.command_long_encode(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0).pack(enc)
    return bytes(out)


class Flooder(threading.Thread):
    def __init__(self, port: int, data: bytes) -> None:
        super().__init__(daemon=True)
        self.sock = socket.create_connection(("127.0.0.1", port))
        self.data, self.sent, self.stop = data, 0, threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            try:
                _, w, _ = select.select([], [self.sock], [], 0.05)
                if w:
                    self.sent += self.sock.send(self.data)
                r, _, _ = select.select([self.sock], [], [], 0)
                if r:
                    self.sock.recv(1 << 16)               # read what the autopilot sends: no backlog drop
            except OSError:
                return


def run_case(kind: str, seconds: float, idle: int) -> dict:
    ap = Autopilot(AutopilotSettings(mavlink_port=0), home_lat_deg=29.7, home_lon_deg=107.3,
                   max_speed_mps=0.8, max_yaw_rate_radps=1.0)
    port = ap.start()
    telem = AutopilotTelemetry(3.0, 4.0, 0.5, 0.0, 0.1, 0.0)
    t = 0.0
    ap.poll(t, telem)
    gcs = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190)
    flooders = [Flooder(port, junk_source(1) if kind == "junk" else frame_source(1))] if kind != "none" else []
    idlers = [socket.create_connection(("127.0.0.1", port)) for _ in range(idle)]
    for f in flooders:
        f.start()
    cpu, beats, positions, next_hb = [], 0, 0, 0.0
    try:
        for _ in range(int(round(seconds / DT_S))):
            t += DT_S
            if t >= next_hb:
                gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                next_hb = t + 1.0
            c0 = time.thread_time()
            ap.poll(t, telem)
            cpu.append(time.thread_time() - c0)
            select.select([gcs.port], [], [], 0.002)
            while (m := gcs.recv_match(blocking=False)) is not None:
                beats += m.get_type() == "HEARTBEAT"
                positions += m.get_type() == "GLOBAL_POSITION_INT"
    finally:
        for f in flooders:
            f.stop.set()
            f.join(timeout=2)
            f.sock.close()
        for s in idlers:
            s.close()
        gcs.close()
        ap.close()
    ms = np.array(cpu) * 1e3
    return {"case": kind, "idle_sockets": idle, "ticks": len(cpu), "poll_cpu_ms_median": float(np.median(ms)),
            "poll_cpu_ms_p99": float(np.percentile(ms, 99)), "poll_cpu_ms_max": float(ms.max()),
            "flood_bytes": sum(f.sent for f in flooders), "bytes_read": int(ap.stats["bytes_received"]),
            "bad_data": int(ap.stats["bad_data"]), "clients_evicted": int(ap.stats["clients_evicted"]),
            "gcs_heartbeat_hz": beats / seconds, "gcs_position_hz": positions / seconds}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=30.0, help="sim seconds per case (20 Hz ticks)")
    ap.add_argument("--idle", type=int, default=10, help="idle sockets beside the flooder")
    ap.add_argument("--json", type=Path, help="write the rows here")
    a = ap.parse_args()
    rows = [run_case(kind, a.seconds, a.idle if kind != "none" else 0) for kind in ("none", "junk", "frames")]
    print(f"{'case':>7} {'idle':>4} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} {'flood MB':>9} {'read MB':>8} "
          f"{'HB Hz':>6} {'pos Hz':>6}")
    for r in rows:
        print(f"{r['case']:>7} {r['idle_sockets']:>4} {r['poll_cpu_ms_median']:7.2f} {r['poll_cpu_ms_p99']:7.2f} "
              f"{r['poll_cpu_ms_max']:7.2f} {r['flood_bytes'] / 1e6:9.2f} {r['bytes_read'] / 1e6:8.2f} "
              f"{r['gcs_heartbeat_hz']:6.2f} {r['gcs_position_hz']:6.2f}")
    ok = all(r["poll_cpu_ms_p99"] < GOAL_P99_MS and r["gcs_heartbeat_hz"] >= 0.8 and r["gcs_position_hz"] >= 5.0
             for r in rows)
    print(f"goal: poll p99 < {GOAL_P99_MS:g} ms CPU, heartbeats >= 0.8 Hz, position >= 5 Hz: "
          f"{'met' if ok else 'NOT met'}")
    if a.json:
        a.json.write_text(json.dumps({"rows": rows, "goal_met": ok}, indent=2))
    return 0 if ok and all(math.isfinite(r["poll_cpu_ms_p99"]) for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
