"""Two whole stacks side by side on one ROS domain, the second in --namespace /asv2: both
missions run (each boat moves, no node restarts), each bag holds its own stack only (the root
stack's recorder leaves out /asv2, the second's records only /asv2 and its own global records), and
each has its own clock and TF tree (/tf vs /asv2/tf). Both run the same seed in lockstep, so
both missions must be the same: neither stack disturbed the other."""
from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

REPO = Path(__file__).resolve().parents[2]
GLOBAL = {"/rosout", "/parameter_events"}
SIM_TIMEOUT_S = 20.0


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bag_topics(bag_dir: Path) -> dict[str, int]:
    with open(bag_dir / "bag_0.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    return {ch.topic: summary.statistics.channel_message_counts.get(cid, 0) for cid, ch in summary.channels.items()}


@pytest.mark.integration
@pytest.mark.timeout(900)
def test_two_namespaced_stacks_on_one_domain(domain_id, tmp_path):
    runs = {}
    for ns in ("/", "/asv2"):
        out = tmp_path / ("root" if ns == "/" else ns.strip("/"))
        cmd = [sys.executable, str(REPO / "bringup" / "run_all.py"), "--scenario", "static", "--lockstep",
               "--timeout", str(SIM_TIMEOUT_S), "--domain-id", str(domain_id), "--namespace", ns,
               "--mavlink-port", str(free_port()), "--out", str(out)]
        runs[ns] = (out, subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
    logs = {ns: p.communicate(timeout=600)[0] for ns, (_o, p) in runs.items()}

    results = {}
    for ns, (out, _p) in runs.items():
        summary = results[ns] = json.loads((out / "summary.json").read_text())
        assert summary["namespace"] == ns, logs[ns][-3000:]
        assert summary["outcome"] in ("completed", "timeout") and summary.get("failure") is None, logs[ns][-3000:]
        assert not any(summary["node_restarts"].values()), summary["node_restarts"]
        assert summary["path_length_m"] > 1.0, logs[ns][-3000:]                  # the boat moved
        assert summary["mission_time_s"] == pytest.approx(SIM_TIMEOUT_S, abs=1.0) or summary["outcome"] == "completed"
        topics = bag_topics(out / "bag")
        prefix = "" if ns == "/" else ns
        for name in ("/clock", "/tf", "/tf_static", "/asv/odom", "/sim/mission_status"):
            assert topics.get(prefix + name, 0) > 0, f"{ns}: {prefix + name} not recorded ({sorted(topics)})"
        if ns == "/":
            assert not [t for t in topics if t.startswith("/asv2/")], sorted(topics)
        else:
            assert not [t for t in topics if not t.startswith("/asv2/") and t not in GLOBAL], sorted(topics)
    # lockstep, same scenario and seed: neither stack disturbed the other, so both ran the same mission
    assert results["/"]["path_length_m"] == results["/asv2"]["path_length_m"]
    assert results["/"]["collected"] == results["/asv2"]["collected"]
