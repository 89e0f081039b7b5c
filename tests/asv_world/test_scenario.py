"""Scenario loading and validation (asv_world.scenario): every bad case names the file and the field;
and the sim node refuses a bad scenario with a clear error and a non-zero exit status."""
import copy
import math

import pytest
import yaml

from asv_world.scenario import ScenarioError, list_scenarios, load_scenario, resolve_scenario

VALID = {
    "description": "test scenario",
    "area": {"x_min": 0.0, "y_min": 0.0, "x_max": 10.0, "y_max": 10.0},
    "reefs": [{"name": "reef_a", "polygon": [[3.0, 3.0], [5.0, 3.0], [5.0, 5.0], [3.0, 5.0]]}],
    "boat": {"start": {"x": 1.0, "y": 1.0, "yaw_deg": 0.0}},
    "mission": {"final_target": [9.0, 2.0]},
    "floaters": {"positions": [[2.0, 8.0], [7.0, 7.0]]},
    "flow": [{"type": "uniform", "velocity_mps": [0.0, 0.1]}],
}


def write(tmp_path, data, name="case.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def mutate(path_and_value):
    data = copy.deepcopy(VALID)
    keys, value = path_and_value
    node = data
    for k in keys[:-1]:
        node = node[k]
    if value is DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return data


DELETE = object()

BAD_CASES = {
    "missing top-level field": ((("boat",), DELETE), "boat", "missing"),
    "missing nested field": ((("mission", "final_target"), DELETE), "mission.final_target", "missing"),
    "bow-tie reef": ((("reefs", 0, "polygon"), [[3.0, 3.0], [5.0, 5.0], [5.0, 3.0], [3.0, 5.0]]),
                     "reefs[0].polygon", "invalid polygon"),
    "reef with two points": ((("reefs", 0, "polygon"), [[3.0, 3.0], [5.0, 5.0]]), "reefs[0].polygon", "at least 3"),
    "start inside a reef": ((("boat", "start"), {"x": 4.0, "y": 4.0}), "boat.start", "reef"),
    "start too close to a reef": ((("boat", "start"), {"x": 2.9, "y": 4.0}), "boat.start", "within"),
    "floater inside a reef": ((("floaters", "positions"), [[2.0, 8.0], [4.5, 3.5]]), "floaters.positions[1]", "reef"),
    "floater outside the area": ((("floaters", "positions"), [[12.0, 8.0]]), "floaters.positions[0]", "outside"),
    "NaN coordinate": ((("floaters", "positions"), [[float("nan"), 8.0]]), "floaters.positions[0][0]", "finite"),
    "infinite area": ((("area", "x_max"), float("inf")), "area.x_max", "finite"),
    "unknown flow term": ((("flow",), [{"type": "tidal", "velocity_mps": [0, 1]}]), "flow[0].type", "unknown flow term"),
    "bad flow parameter": ((("flow",), [{"type": "periodic", "amplitude_mps": [0, 0.1], "period_s": 0.0}]),
                           "flow[0]", "period_s"),
    "unknown field": ((("boat", "colour"), "red"), "boat.colour", "unknown field"),
    "unknown top-level field": ((("weather",), "rain"), "weather", "unknown field"),
    "negative speed": ((("boat", "max_speed_mps"), -0.8), "boat.max_speed_mps", "must be"),
    "string for a number": ((("mission", "timeout_s"), "long"), "mission.timeout_s", "expected a number"),
    "target outside the area": ((("mission", "final_target"), [11.0, 2.0]), "mission.final_target", "outside"),
    # caps (module docstring of asv_world.scenario)
    "latitude past 85": ((("home",), {"latitude_deg": 85.5}), "home.latitude_deg", "must be <= 85"),
    "latitude -90": ((("home",), {"latitude_deg": -90.0}), "home.latitude_deg", "must be >= -85"),
    "area wider than 2 km": ((("area", "x_max"), 2000.5), "area.x_max", "cap of 2000 m"),
    "area taller than 2 km": ((("area", "y_min"), -1995.0), "area.y_max", "cap of 2000 m"),
    "too many floaters": ((("floaters", "positions"), [[2.0, 8.0]] * 1001), "floaters.positions", "cap of 1000"),
    "too many reefs": ((("reefs",), [{"polygon": [[3.0, 3.0], [5.0, 3.0], [5.0, 5.0]]}] * 201), "reefs", "cap of 200"),
    "reef with too many vertices": ((("reefs", 0, "polygon"), [[3.0 + 1e-3 * i, 3.0] for i in range(1001)]),
                                    "reefs[0].polygon", "1001 vertices: more than the cap of 1000"),
    "too many reef vertices in all": ((("reefs",), [{"polygon": [[4.0 + 0.9 * math.cos(k * 2 * math.pi / 1000),
                                                                  4.0 + 0.9 * math.sin(k * 2 * math.pi / 1000)]
                                                                 for k in range(1000)]}] * 21),
                                      "reefs[20].polygon", "cap of 20000 in all"),
    "too many obstacles": ((("obstacles",), [{"radius_m": 0.2, "start": [5, 8], "velocity_mps": [0, 0]}] * 51),
                           "obstacles", "cap of 50"),
    "too many waypoints": ((("obstacles",), [{"radius_m": 0.2, "waypoints": [[5, 8], [6, 8]] * 51, "speed_mps": 0.1}]),
                           "obstacles[0].waypoints", "cap of 100"),
    "too many segments": ((("mission", "segments"), [{"final_target": [9.0, 2.0]}] * 51), "mission.segments", "cap of 50"),
    "too many flow terms": ((("flow",), [{"type": "uniform", "velocity_mps": [0.0, 0.01]}] * 17), "flow", "cap of 16"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_scenario_names_file_and_field(tmp_path, case):
    change, field, words = BAD_CASES[case]
    p = write(tmp_path, mutate(change))
    with pytest.raises(ScenarioError) as ei:
        load_scenario(p)
    err = ei.value
    assert err.file == str(p)
    assert err.field_path == field
    assert words in err.message
    assert str(p) in str(err) and field in str(err)


def test_not_yaml_and_missing_file(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text("area: [1, 2\n")
    with pytest.raises(ScenarioError, match="not valid YAML") as ei:
        load_scenario(p)
    assert ei.value.file == str(p)
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "nope.yaml")


def test_values_at_the_caps_load(tmp_path):
    """The caps themselves are allowed: latitude +-85, a 2 km side, 1000 floaters."""
    data = mutate((("home",), {"latitude_deg": -85.0, "longitude_deg": 180.0}))
    data["area"] = {"x_min": -1000.0, "y_min": 0.0, "x_max": 1000.0, "y_max": 2000.0}
    data["floaters"]["positions"] = [[-900.0 + 1.7 * i, 1500.0] for i in range(1000)]
    sc = load_scenario(write(tmp_path, data))
    assert sc.home_lat_deg == -85.0 and len(sc.floaters) == 1000 and sc.area[2] - sc.area[0] == 2000.0


def test_oversized_file_is_refused_before_parsing(tmp_path):
    from asv_world.scenario import MAX_FILE_BYTES
    p = tmp_path / "huge.yaml"
    p.write_text("description: x\n# " + "x" * MAX_FILE_BYTES + "\n")
    with pytest.raises(ScenarioError, match="larger than the cap") as ei:
        load_scenario(p)
    assert ei.value.field_path == "<file>"


def test_valid_scenario_values(tmp_path):
    sc = load_scenario(write(tmp_path, VALID, "ok.yaml"))
    assert sc.name == "ok"
    assert sc.start_xy == (1.0, 1.0) and sc.start_yaw_rad == 0.0
    assert sc.final_target == (9.0, 2.0) and len(sc.segments) == 1
    assert sc.floaters == ((2.0, 8.0), (7.0, 7.0))
    assert sc.flow.velocity([[5.0, 5.0]], 0.0).tolist() == [[0.0, 0.1]]
    # defaults from the paper
    assert (sc.max_speed_mps, sc.max_accel_mps2, sc.dt_s) == (0.8, 0.8, 0.05)


def test_every_shipped_scenario_loads():
    names = [n for n, _ in list_scenarios()]
    assert "uniform_0p10" in names
    for n in names:
        sc = load_scenario(resolve_scenario(n))
        assert sc.name == n and math.isfinite(sc.timeout_s)


@pytest.mark.integration
def test_sim_node_refuses_a_bad_scenario(tmp_path, domain_id):
    from rostest_helpers import NodeProcess
    p = write(tmp_path, mutate(BAD_CASES["floater inside a reef"][0]), "bad.yaml")
    proc = NodeProcess("asv_sim.sim_node", domain_id, params={"scenario_path": str(p), "mavlink_port": 0},
                       log_dir=tmp_path)
    try:
        rc = proc.proc.wait(timeout=60)
    finally:
        proc.stop()
    log = proc.log_path.read_text(errors="replace")
    assert rc != 0
    assert "cannot start" in log and str(p) in log and "floaters.positions[1]" in log
