"""Field metadata and checks for settings dataclasses, free of rclpy so pure cores can use them.

``asv_common.params`` re-exports both names; cores import them from here::

    from asv_common.spec import require, spec
"""
from __future__ import annotations


def spec(description: str, lo: float | None = None, hi: float | None = None, *,
         read_only: bool = False) -> dict:
    """Field metadata for a settings dataclass field: description and inclusive range."""
    return {"description": description, "lo": lo, "hi": hi, "read_only": read_only}


def require(cond: bool, field_name: str, message: str) -> None:
    """Raise ValueError naming the field when cond is false (for __post_init__ checks)."""
    if not cond:
        raise ValueError(f"{field_name}: {message}")
