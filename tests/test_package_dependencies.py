"""Every import of a package is declared in its package.xml under a rosdep key (``rosdep check``
without a rosdep database): a ROS package by its name, a Python library by the key that installs it
(``python3-numpy``, ``python3-pymavlink-pip``, ...). Keys that the upstream rosdep database does not
have are defined in docs/rosdep.yaml (pip installers), which a user adds as a rosdep source."""
from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
PACKAGE_DIRS = sorted([p.parent for p in (REPO / "src").glob("*/package.xml")] + [REPO / "bringup"])
# import name -> rosdep key, for the Python libraries the packages use
PYTHON_KEYS = {
    "numpy": "python3-numpy", "scipy": "python3-scipy", "shapely": "python3-shapely", "yaml": "python3-yaml",
    "psutil": "python3-psutil", "matplotlib": "python3-matplotlib", "pymavlink": "python3-pymavlink-pip",
    "mcap": "python3-mcap-pip", "mcap_ros2": "python3-mcap-ros2-support-pip", "rerun": "python3-rerun-sdk-pip", "rerun_cli": "python3-rerun-sdk-pip",
    "rosbags": "python3-rosbags-pip",
}
# keys of the upstream rosdep database (rosdistro rosdep/python.yaml) the packages use
UPSTREAM_KEYS = {"python3-numpy", "python3-scipy", "python3-shapely", "python3-yaml", "python3-psutil",
                 "python3-matplotlib", "python3-pymavlink-pip", "python3-pytest"}
PROJECT_ROSDEP = REPO / "docs" / "rosdep.yaml"
DEP_TAGS = ("depend", "exec_depend", "build_export_depend")


def package_name(pkg_dir: Path) -> str:
    return ET.parse(pkg_dir / "package.xml").getroot().findtext("name")


def declared(pkg_dir: Path, tags=DEP_TAGS) -> set[str]:
    root = ET.parse(pkg_dir / "package.xml").getroot()
    return {e.text.strip() for tag in tags for e in root.iter(tag)}


def python_sources(pkg_dir: Path) -> list[Path]:
    name = package_name(pkg_dir)
    files = list((pkg_dir / name).rglob("*.py")) if (pkg_dir / name).is_dir() else []
    return files + list((pkg_dir / "launch").glob("*.py"))


def imported_top_levels(path: Path) -> set[str]:
    """Top-level names of every absolute import in the file (also the ones inside functions)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
    return out - {"__future__"}


def ros_package_known(name: str) -> bool:
    """A ROS package: in this workspace or installed under an ament prefix (the venv, install/)."""
    if any(package_name(d) == name for d in PACKAGE_DIRS):
        return True
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        get_package_prefix(name)
        return True
    except PackageNotFoundError:
        return name in ("launch", "launch_ros")        # ROS 2's launch: not on PyPI (../shared/ros-launch)


def required_keys(pkg_dir: Path) -> dict[str, str]:
    """rosdep key -> a file that needs it."""
    own = package_name(pkg_dir)
    keys: dict[str, str] = {}
    for f in python_sources(pkg_dir):
        for name in imported_top_levels(f):
            if name == own or name in sys.stdlib_module_names:
                continue
            key = PYTHON_KEYS.get(name) or (name if ros_package_known(name) else None)
            assert key is not None, f"{f.relative_to(REPO)} imports {name}: neither a ROS package nor in PYTHON_KEYS"
            keys.setdefault(key, str(f.relative_to(REPO)))
    return keys


@pytest.mark.parametrize("pkg_dir", PACKAGE_DIRS, ids=lambda p: p.name)
def test_every_import_is_declared(pkg_dir):
    missing = {k: f for k, f in required_keys(pkg_dir).items() if k not in declared(pkg_dir)}
    assert not missing, f"{pkg_dir.name}/package.xml lacks (key: importing file) {missing}"


@pytest.mark.parametrize("pkg_dir", PACKAGE_DIRS, ids=lambda p: p.name)
def test_every_key_resolves(pkg_dir):
    """Every declared key is a ROS package, an upstream rosdep key or one of docs/rosdep.yaml."""
    project = set(yaml.safe_load(PROJECT_ROSDEP.read_text()))
    all_tags = DEP_TAGS + ("build_depend", "buildtool_depend", "test_depend")
    unknown = [k for k in declared(pkg_dir, all_tags)
               if not (k in UPSTREAM_KEYS or k in project or ros_package_known(k))]
    assert not unknown, f"{pkg_dir.name}: keys rosdep cannot resolve: {unknown}"


def test_project_rosdep_keys_install_what_the_imports_need():
    rules = yaml.safe_load(PROJECT_ROSDEP.read_text())
    for name, key in PYTHON_KEYS.items():
        if key in UPSTREAM_KEYS:
            continue
        assert key in rules, f"{key} (import {name}) is neither upstream nor in {PROJECT_ROSDEP.name}"
        for platform in ("debian", "ubuntu"):
            assert rules[key][platform]["pip"]["packages"], (key, platform)


def test_the_scan_sees_lazy_imports(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("import os\nfrom . import x\n\ndef g():\n    import numpy as np\n    from shapely.geometry import Point\n")
    assert imported_top_levels(f) == {"os", "numpy", "shapely"}
