"""The nodes' parameter files (bringup/config/<node>.yaml), read without ROS.

A parameter file holds one node's overrides of its settings dataclasses (the dataclass defaults
are the tuned values). ``node_parameters`` flattens a file the way ROS does (nested keys joined
with dots: ``critics.apf.weight``); ``settings_from`` builds one settings dataclass from flat
parameters the way the node's ``SettingsBinding(prefix=...)`` does.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Mapping

import yaml

from asv_common.share import share_path

CONFIG_DIR = share_path("config")   # share/asv_bringup/config, or bringup/config in the source tree


def node_parameters(node: str, config_dir: Path = CONFIG_DIR) -> dict[str, Any]:
    """The flat ``ros__parameters`` of ``config_dir/<node>.yaml`` ({} without a file)."""
    path = Path(config_dir) / f"{node}.yaml"
    if not path.is_file():
        return {}
    doc = yaml.safe_load(path.read_text()) or {}
    out: dict[str, Any] = {}

    def walk(d: dict, prefix: str) -> None:
        for k, v in d.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}{k}.")
            else:
                out[f"{prefix}{k}"] = v
    section = doc.get(f"/**/{node}", doc.get(node))     # the files use /**/<node>: any namespace
    walk((section or {}).get("ros__parameters") or {}, "")
    return out


def settings_from(settings_type, params: Mapping[str, Any], prefix: str = "", base=None):
    """settings_type from the params under prefix (its own fields only); the fields not given keep
    base's values (the dataclass defaults without base). Lists become tuples."""
    names = {f.name for f in dataclasses.fields(settings_type)}
    kw = {k[len(prefix):]: (tuple(v) if isinstance(v, list) else v) for k, v in params.items()
          if k.startswith(prefix) and k[len(prefix):] in names}
    return dataclasses.replace(base, **kw) if base is not None else settings_type(**kw)
