"""Where the bringup package's data lives: ``share/asv_bringup/`` (config/, scenarios/, launch/).

An installed workspace (``colcon build``, ``ros2 run``, ``ros2 launch``) has it under the
``asv_bringup`` prefix found through the ament index; the source tree (``python3
bringup/run_all.py``, the tests) has it in ``bringup/``, which is the fallback when the ament
index does not know the package.
"""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path

PACKAGE = "asv_bringup"
SOURCE_DIR = Path(__file__).resolve().parents[3] / "bringup"     # src/asv_common/asv_common -> repo


@lru_cache(maxsize=None)
def bringup_share() -> Path:
    """``share/asv_bringup`` of the installed package, else the source tree's ``bringup/`` (also
    when that does not exist: a file looked up there is then reported missing with its path)."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            return Path(get_package_share_directory(PACKAGE))
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    return SOURCE_DIR


def share_path(*parts: str) -> Path:
    """A path under :func:`bringup_share`: ``share_path("scenarios")``, ``share_path("config", "x.yaml")``."""
    return bringup_share().joinpath(*parts)
