"""Package boundaries: what drives a real boat or reads a real sensor must not need the simulator.

Static check of every ``import`` in a package's modules (ast, nothing is imported)."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"


def imported_packages(package: str) -> dict[str, set[str]]:
    """{top-level package imported: {module files importing it}} over src/<package>/<package>/."""
    found: dict[str, set[str]] = {}
    for path in sorted((SRC / package / package).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for n in names:
                found.setdefault(n.split(".")[0], set()).add(path.name)
    return found


@pytest.mark.parametrize("package", ["asv_mavlink", "uav_flow_sensor", "drift_predictor", "global_planner",
                                     "dwa_controller", "asv_common", "asv_world"])
def test_no_package_but_the_simulator_itself_imports_the_boat_simulator(package):
    assert "asv_sim" not in imported_packages(package), imported_packages(package).get("asv_sim")


def test_the_world_description_needs_no_ros_and_no_other_project_package():
    project = {p.name for p in SRC.iterdir() if (p / "package.xml").is_file()}
    used = imported_packages("asv_world")
    assert not ({"rclpy"} | project - {"asv_world"}) & set(used), sorted(used)


def test_the_check_sees_imports():
    assert "asv_world" in imported_packages("uav_flow_sensor")
    assert "asv_world" in imported_packages("asv_sim")
