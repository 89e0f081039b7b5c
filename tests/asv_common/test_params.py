"""SettingsBinding declares parameters from a frozen dataclass and rejects invalid updates."""
from dataclasses import dataclass, field

import pytest
import rclpy
from rclpy.parameter import Parameter

from asv_common.params import SettingsBinding, require, spec


@dataclass(frozen=True)
class _Settings:
    max_speed_mps: float = field(default=0.8, metadata=spec("max speed [m/s]", 0.0, 5.0))
    samples: int = field(default=11, metadata=spec("samples", 1, 100))
    name: str = field(default="improved", metadata=spec("variant"))
    targets_xy: tuple[float, ...] = field(default=(), metadata=spec("flat targets"))
    enabled: bool = True

    def __post_init__(self):
        require(self.max_speed_mps > 0.0, "max_speed_mps", f"must be > 0, got {self.max_speed_mps}")
        require(len(self.targets_xy) % 2 == 0, "targets_xy", "needs pairs")


@pytest.fixture
def node(domain_id):
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    n = rclpy.create_node("params_test", context=ctx)
    yield n
    n.destroy_node()
    rclpy.try_shutdown(context=ctx)


def test_declares_every_field_with_descriptor(node):
    b = SettingsBinding(node, _Settings, prefix="x.")
    assert b.settings == _Settings()
    desc = node.describe_parameter("x.max_speed_mps")
    assert "max speed" in desc.description
    assert desc.floating_point_range[0].to_value == 5.0
    assert node.describe_parameter("x.samples").integer_range[0].from_value == 1


def test_valid_update_rebuilds_settings_and_calls_back(node):
    seen = []
    b = SettingsBinding(node, _Settings, on_change=seen.append)
    res = node.set_parameters([Parameter("max_speed_mps", value=1.5),
                               Parameter("targets_xy", value=[9.0, 2.0])])
    assert all(r.successful for r in res)
    assert b.settings.max_speed_mps == 1.5 and b.settings.targets_xy == (9.0, 2.0)
    assert seen and seen[-1] is b.settings


@pytest.mark.parametrize("name,value,fragment", [
    ("max_speed_mps", 0.0, "must be > 0"),       # rejected by __post_init__
    ("max_speed_mps", 7.0, ""),                  # rejected by the descriptor range
    ("targets_xy", [1.0, 2.0, 3.0], "pairs"),
])
def test_invalid_update_is_rejected_with_reason(node, name, value, fragment):
    b = SettingsBinding(node, _Settings)
    before = b.settings
    res = node.set_parameters([Parameter(name, value=value)])
    assert not res[0].successful
    assert fragment in res[0].reason
    assert b.settings == before


def test_invalid_initial_value_raises_naming_field(node):
    @dataclass(frozen=True)
    class Bad:
        max_speed_mps: float = -1.0

        def __post_init__(self):
            require(self.max_speed_mps > 0.0, "max_speed_mps", "must be > 0")

    with pytest.raises(ValueError, match="max_speed_mps"):
        SettingsBinding(node, Bad)
