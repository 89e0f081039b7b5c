"""Bind a frozen settings dataclass to ROS parameters.

Every algorithm keeps one frozen dataclass of settings, checked in ``__post_init__`` (raise
``ValueError`` naming the field). The node declares one parameter per field, each with a
ParameterDescriptor built from the field's metadata (description and range), and rebuilds the
dataclass on every parameter change: an invalid value is rejected with ``successful=False`` and
the dataclass's own reason, never accepted and ignored.

    @dataclass(frozen=True)
    class DwaSettings:
        max_speed_mps: float = field(default=0.8, metadata=spec("max surge speed [m/s]", 0.0, 5.0))

    self._binding = SettingsBinding(self, DwaSettings, prefix="dwa.", on_change=self._settings_changed)
    settings = self._binding.settings
"""
from __future__ import annotations

import dataclasses
import typing
from typing import Any, Callable

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.parameter import Parameter

from .spec import require, spec  # noqa: F401  (re-exported; pure cores import asv_common.spec)


_ARRAY_TYPES = {float: Parameter.Type.DOUBLE_ARRAY, int: Parameter.Type.INTEGER_ARRAY,
                str: Parameter.Type.STRING_ARRAY, bool: Parameter.Type.BOOL_ARRAY}
_SCALAR_TYPES = {float: Parameter.Type.DOUBLE, int: Parameter.Type.INTEGER,
                 str: Parameter.Type.STRING, bool: Parameter.Type.BOOL}


def _param_type(hint: Any) -> tuple[Parameter.Type, Callable[[Any], Any]]:
    origin = typing.get_origin(hint)
    if origin in (tuple, list):
        args = [a for a in typing.get_args(hint) if a is not Ellipsis]
        elem = args[0] if args else float
        return _ARRAY_TYPES[elem], (lambda v, e=elem: tuple(e(x) for x in v))
    if hint in _SCALAR_TYPES:
        return _SCALAR_TYPES[hint], hint
    raise TypeError(f"unsupported settings field type {hint!r}")


def descriptor_for(f: dataclasses.Field, ptype: Parameter.Type) -> ParameterDescriptor:
    md = f.metadata or {}
    d = ParameterDescriptor(description=md.get("description", f.name), type=ptype.value,
                            read_only=bool(md.get("read_only", False)))
    lo, hi = md.get("lo"), md.get("hi")
    if lo is not None and hi is not None:
        if ptype == Parameter.Type.DOUBLE:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        elif ptype == Parameter.Type.INTEGER:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    return d


class SettingsBinding:
    """Declares parameters for a frozen dataclass and keeps a validated instance of it."""

    def __init__(self, node, cls: type, *, prefix: str = "",
                 on_change: Callable[[Any], None] | None = None) -> None:
        if not (dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen):
            raise TypeError(f"{cls.__name__} must be a frozen dataclass")
        self._node = node
        self._cls = cls
        self._prefix = prefix
        self._on_change = on_change
        hints = typing.get_type_hints(cls)
        self._fields: dict[str, tuple[dataclasses.Field, Callable[[Any], Any]]] = {}
        values = {}
        for f in dataclasses.fields(cls):
            if not f.init:
                continue
            ptype, conv = _param_type(hints[f.name])
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            name = prefix + f.name
            desc = descriptor_for(f, ptype)
            if isinstance(default, (tuple, list)):
                param = node.declare_parameter(name, list(default) if default else ptype, desc)
            else:
                if ptype == Parameter.Type.DOUBLE:
                    default = float(default)  # an int literal default must not make it an INTEGER parameter
                param = node.declare_parameter(name, default, desc)
            self._fields[name] = (f, conv)
            value = param.value
            values[f.name] = conv(value) if value is not None else conv(default)
        try:
            self.settings = cls(**values)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{node.get_name()}: invalid parameters for {cls.__name__}: {exc}") from exc
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        updates = {}
        for p in params:
            if p.name not in self._fields:
                continue
            f, conv = self._fields[p.name]
            try:
                updates[f.name] = conv(p.value)
            except (TypeError, ValueError) as exc:
                return SetParametersResult(successful=False, reason=f"{p.name}: {exc}")
        if not updates:
            return SetParametersResult(successful=True)
        try:
            new = dataclasses.replace(self.settings, **updates)
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=f"{self._cls.__name__}: {exc}")
        self.settings = new
        if self._on_change is not None:
            self._on_change(new)
        return SetParametersResult(successful=True)
