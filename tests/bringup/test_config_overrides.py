"""bringup/config/*.yaml hold overrides only: the tuned values are the settings dataclasses'
defaults, and a parameter file that restates one keeps a second copy that drifts (it did: the
harness and the tests built the defaults and tested another controller than the missions ran).

Every key of every parameter file is looked up the way its node declares it: the node module's
``SettingsBinding(self, <settings class>, prefix=...)`` calls, evaluated as written."""
from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
from pathlib import Path

import pytest

from asv_bringup.config import CONFIG_DIR, node_parameters
from asv_bringup.orchestrator import RECORDER, STACK, VIEWER

NODES = {spec.name: spec.module for spec in (*STACK, RECORDER, VIEWER)}


class _Anything:
    """Stands in for the node (``self``) while a binding expression is evaluated."""

    def __getattr__(self, _name):
        return self

    def __call__(self, *_a, **_k):
        return self


def node_bindings(module_name: str) -> list[tuple[str, type]]:
    """(prefix, settings class) of every SettingsBinding the node module creates."""
    module = importlib.import_module(module_name)
    found: list[tuple[str, type]] = []

    def record(_node, settings_type, *, prefix: str = "", on_change=None):
        found.append((prefix, settings_type))
        return _Anything()

    for n in ast.walk(ast.parse(inspect.getsource(module))):
        value = getattr(n, "value", None)
        if not isinstance(n, (ast.Assign, ast.AnnAssign)) or value is None:
            continue
        if any(isinstance(c, ast.Call) and getattr(c.func, "id", None) == "SettingsBinding" for c in ast.walk(value)):
            eval(compile(ast.Expression(value), module_name, "eval"),  # noqa: S307 - the node's own source
                 {**vars(module), "self": _Anything(), "SettingsBinding": record})
    return found


def _default(f: dataclasses.Field):
    return f.default if f.default is not dataclasses.MISSING else f.default_factory()


def _same(value, default) -> bool:
    if isinstance(value, bool) or isinstance(default, bool):
        return value is default
    if isinstance(value, list):
        return isinstance(default, (tuple, list)) and tuple(value) == tuple(default)
    return value == default


def restated(node: str, config_dir: Path = CONFIG_DIR) -> tuple[list[tuple[str, str]], list[str]]:
    """([(key, settings class name)] restating a default, [keys no binding declares]) of the
    node's parameter file."""
    fields = {}
    for prefix, cls in node_bindings(NODES[node]):
        for f in dataclasses.fields(cls):
            fields.setdefault(prefix + f.name, []).append((cls, f))
    same, unknown = [], []
    for key, value in node_parameters(node, config_dir).items():
        owners = fields.get(key, [])
        if len(owners) != 1:
            unknown.append(key)
            continue
        cls, f = owners[0]
        if _same(value, _default(f)):
            same.append((key, cls.__name__))
    return same, unknown


def test_the_bindings_are_found_as_the_nodes_declare_them():
    from dwa_controller.critics import ApfSettings
    from dwa_controller.dwa import DwaSettings
    from dwa_controller.give_way import GiveWaySettings
    from dwa_controller.progress import ProgressSettings
    b = node_bindings("dwa_controller.node")
    assert ("", DwaSettings) in b and ("progress.", ProgressSettings) in b and ("critics.apf.", ApfSettings) in b
    assert ("give_way.", GiveWaySettings) in b
    assert len(b) == 5 + 8                     # node, dwa, segments, progress, give_way + one per critic
    from global_planner.rrt import RrtSettings
    from global_planner.traffic import TrafficSettings
    gp = node_bindings("global_planner.node")
    assert ("", RrtSettings) in gp and ("traffic.", TrafficSettings) in gp


def test_a_restated_default_and_an_unknown_key_are_caught(tmp_path):
    (tmp_path / "dwa_controller.yaml").write_text(
        "dwa_controller:\n  ros__parameters:\n    turn_speed_mps: 0.5\n    horizon_s: 3.0\n"
        "    require_map: true\n    critics:\n      apf: {weight: 2.0, eta: 0.5}\n    no_such_parameter: 1\n")
    same, unknown = restated("dwa_controller", tmp_path)
    assert same == [("horizon_s", "DwaSettings"), ("require_map", "NodeSettings"), ("critics.apf.eta", "ApfSettings")]
    assert unknown == ["no_such_parameter"]


FILES = sorted(n for n in NODES if (CONFIG_DIR / f"{n}.yaml").is_file())


@pytest.mark.parametrize("node", FILES)
def test_parameter_files_name_only_declared_parameters(node):
    assert restated(node)[1] == [], f"{node}.yaml: keys no settings class of the node declares"


@pytest.mark.parametrize("node,settings", [
    (n, c.__name__) for n in FILES for c in dict.fromkeys(cls for _p, cls in node_bindings(NODES[n]))])
def test_parameter_files_hold_overrides_only(node, settings):
    same = [key for key, cls in restated(node)[0] if cls == settings]
    assert not same, f"{node}.yaml restates {settings} defaults (delete them, or change the default): {same}"
