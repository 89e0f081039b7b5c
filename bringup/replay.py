"""Replay a recorded bag onto live ROS topics, or convert it to rerun: `python3 bringup/replay.py --help`
(the command line is asv_bringup.replay_cli; installed: `ros2 run asv_bringup replay`)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bringup"))
import bootstrap  # noqa: E402

bootstrap.enter()

from asv_bringup.replay_cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
