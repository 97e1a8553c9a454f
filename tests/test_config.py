"""Pipeline config validation and overrides."""

import pytest

from uvservo.config import apply_overrides, load_config, parse_config
from uvservo.errors import ConfigError

BASE = {
    "robot": {"name": "puma560"},
    "camera": {"name": "pinhole"},
    "extractor": {"name": "projected"},
    "feature": {"name": "image-points"},
    "estimator": {"name": "broyden"},
    "control": {"name": "proportional", "gain": 0.2},
}


def test_valid_config_parses_with_defaults():
    cfg = parse_config(BASE)
    assert cfg.control.params == {"gain": 0.2}
    assert cfg.run.max_iterations == 1000
    assert cfg.scenario.pivot == "camera"


@pytest.mark.parametrize(
    "patch, expected",
    [
        ({"run": {"max_iteration": 5}}, "run.max_iteration: unknown key 'max_iteration'; did you mean 'max_iterations'?"),
        ({"scenario": {"pivot": "middle"}}, "scenario.pivot"),
        ({"scenario": {"rotation_deg": [0, 0]}}, "scenario.rotation_deg"),
        ({"scenario": {"points_m": [[0, 0, -1]] * 6}}, "in front of the initial camera"),
        ({"run": {"max_iterations": 0}}, "run.max_iterations"),
        ({"contrl": {"name": "x"}}, "contrl: unknown key 'contrl'; did you mean 'control'?"),
    ],
)
def test_errors_name_the_key_path(patch, expected):
    data = {**BASE, **patch}
    with pytest.raises(ConfigError) as info:
        parse_config(data)
    assert expected in str(info.value)


def test_missing_table_is_named():
    data = dict(BASE)
    del data["camera"]
    with pytest.raises(ConfigError, match="camera: required key is missing"):
        parse_config(data)


def test_overrides_parse_toml_values():
    out = apply_overrides(BASE, ["control.gain=0.5", "scenario.rotation_deg=[0, 0, 85]", "estimator.name=kalman", "run.seed=3"])
    assert out["control"]["gain"] == 0.5
    assert out["scenario"]["rotation_deg"] == [0, 0, 85]
    assert out["estimator"]["name"] == "kalman"
    assert BASE["control"]["gain"] == 0.2  # the input is not mutated


@pytest.mark.parametrize("bad", ["control.gain", "=3", "control..gain=1", "control.gain.x=1"])
def test_bad_overrides(bad):
    with pytest.raises(ConfigError):
        apply_overrides(BASE, [bad])


def test_load_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[robot\nname = 1")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
