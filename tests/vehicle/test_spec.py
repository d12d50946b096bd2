"""The vehicle spec: the paper's numbers, validation messages naming key and range."""

import pytest
import yaml

from forkpilot.errors import ConfigError
from forkpilot.vehicle.spec import default_spec, default_spec_text, load_spec, spec_from_dict


def test_paper_parameters():
    s = default_spec()
    g = s.geometry
    assert (g.wheelbase_m, g.wheel_radius_m, g.width_m, g.length_m, g.height_m) == (1.275, 0.1, 1.1, 1.7, 2.0)
    assert s.drive.max_speed_mps == 2.0 and s.drive.typical_speed_mps == 1.0
    assert s.odometry.period_s == 0.01
    assert len(s.sensors.sonar.mounts) == 5
    # P lies inside the footprint, the front wheel too
    xs = [c[0] for c in g.footprint]
    assert min(xs) < 0.0 < g.wheelbase_m < max(xs)


def _with(path, value):
    d = yaml.safe_load(default_spec_text())
    node = d
    *head, last = path.split(".")
    for k in head:
        node = node[k]
    node[last] = value
    return d


@pytest.mark.parametrize(
    "key, value, expect",
    [
        ("geometry.wheelbase_m", -1.0, "geometry.wheelbase_m"),
        ("drive.max_speed_mps", 50.0, "allowed: > 0.0 and <= 10.0"),
        ("steering.max_angle_rad", 2.0, "steering.max_angle_rad"),
        ("geometry.rear_overhang_m", 1.0, "must not exceed geometry.length_m"),
        ("drive.typical_speed_mps", 3.0, "drive.typical_speed_mps"),
        ("geometry.wheelbase_m", "long", "geometry.wheelbase_m"),
    ],
)
def test_bad_values_name_key(key, value, expect):
    with pytest.raises(ConfigError, match=None) as exc:
        spec_from_dict(_with(key, value))
    assert expect in str(exc.value)


def test_unknown_key_refused():
    d = yaml.safe_load(default_spec_text())
    d["drive"]["max_sped_mps"] = 1.0
    with pytest.raises(ConfigError) as exc:
        spec_from_dict(d)
    assert "drive.max_sped_mps" in str(exc.value)


def test_user_file_round_trip(tmp_path):
    d = _with("geometry.wheelbase_m", 1.5)
    p = tmp_path / "truck.yaml"
    p.write_text(yaml.safe_dump(d))
    assert load_spec(p).geometry.wheelbase_m == 1.5


def test_missing_and_broken_files(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_spec(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("geometry: [unclosed")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_spec(bad)
    bad.write_text("- just a list")
    with pytest.raises(ConfigError, match="mapping"):
        load_spec(bad)
