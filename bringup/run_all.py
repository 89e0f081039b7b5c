"""Run the UAV-ASV cleaning stack on a scenario: `python3 bringup/run_all.py --help`."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bringup"))
import bootstrap  # noqa: E402

bootstrap.enter()

from asv_bringup.orchestrator import main  # noqa: E402
from asv_common.process import exit_now  # noqa: E402

if __name__ == "__main__":
    exit_now(main())     # the summary and logs are written: no interpreter teardown (0.2-0.3 CPU-s)
