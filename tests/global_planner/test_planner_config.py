"""bringup/config/global_planner.yaml lists only overrides: every key is a field of one of the
node's settings dataclasses and none restates its default (the tuned values are the defaults)."""
from __future__ import annotations

import dataclasses

from asv_bringup.config import node_parameters
from global_planner.node import PlannerNodeSettings
from global_planner.ordering import OrderSettings
from global_planner.rrt import RrtSettings
SETTINGS = (PlannerNodeSettings, RrtSettings, OrderSettings)


def _params() -> dict:
    return node_parameters("global_planner")


def test_every_key_is_a_settings_field():
    names = {f.name for cls in SETTINGS for f in dataclasses.fields(cls)}
    assert set(_params()) <= names, set(_params()) - names


def test_no_key_restates_a_default():
    params = _params()
    same = [f"{cls.__name__}.{f.name}" for cls in SETTINGS for f in dataclasses.fields(cls)
            if f.name in params and params[f.name] == getattr(cls(), f.name)]
    assert not same, f"restated defaults: {same}"


def test_the_overrides_build_valid_settings():
    params = _params()
    for cls in SETTINGS:
        names = {f.name for f in dataclasses.fields(cls)}
        cls(**{k: v for k, v in params.items() if k in names})
