"""Bad config input gets a ConfigError naming the key: unreadable files, non-finite numbers, booleans
for numbers, out-of-range angles and seeds; and "none" sets a field that may be None."""

import math

import pytest

from uvservo import Pipeline
from uvservo.config import ComponentConfig, ScenarioConfig, RunConfig, load_config, parse_config
from uvservo.errors import ConfigError
from uvservo.registry import default_registry

BASE_TOML = """
[robot]
name = "puma560"
[camera]
name = "pinhole"
[extractor]
name = "projected"
[feature]
name = "image-points"
[estimator]
name = "broyden"
[control]
name = "proportional"
"""


def write(tmp_path, text: str | bytes):
    path = tmp_path / "c.toml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


def build(tmp_path, extra: str = "", overrides=None) -> Pipeline:
    return Pipeline.from_config(load_config(write(tmp_path, BASE_TOML + extra), overrides))


@pytest.mark.parametrize(
    "content, expected",
    [
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe", "is not UTF-8 text"),
        ("[run]\nseed = 1\n".encode("utf-16"), "is not UTF-8 text"),
        (b"[run]\nseed = \x00\n", "is not valid TOML"),
    ],
)
def test_binary_or_non_utf8_file(tmp_path, content, expected):
    with pytest.raises(ConfigError, match=expected):
        load_config(write(tmp_path, content))


def test_directory_as_config(tmp_path):
    with pytest.raises(ConfigError, match="is a directory"):
        load_config(tmp_path)


@pytest.mark.parametrize("table", ["rotation_deg", "translation_m"])
@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_scenario_non_finite(tmp_path, table, bad):
    with pytest.raises(ConfigError, match=rf"scenario\.{table}\.1: Input should be a finite number"):
        load_config(write(tmp_path, BASE_TOML + f"[scenario]\n{table} = [0, {bad}, 0]\n"))


@pytest.mark.parametrize("angle", [180.5, -181, 360, 1e9])
def test_rotation_beyond_180_rejected(tmp_path, angle):
    with pytest.raises(ConfigError, match=r"scenario\.rotation_deg: .*\[-180, 180\] degrees"):
        load_config(write(tmp_path, BASE_TOML + f"[scenario]\nrotation_deg = [0, 0, {angle}]\n"))
    assert "[-180, 180]" in ScenarioConfig.model_fields["rotation_deg"].description


def test_rotation_at_180_accepted():
    assert ScenarioConfig(rotation_deg=(-180, 0, 180)).rotation_deg == (-180.0, 0.0, 180.0)


def test_negative_seed_rejected(tmp_path):
    with pytest.raises(ConfigError, match=r"run\.seed: Input should be greater than or equal to 0"):
        load_config(write(tmp_path, BASE_TOML + "[run]\nseed = -5\n"))


@pytest.mark.parametrize(
    "table, key",
    [
        ("camera", "focal_length_px"),
        ("camera", "noise_std_px"),
        ("control", "gain"),
        ("control", "max_joint_speed_rad_s"),
        ("estimator", "health_max_condition"),
    ],
)
@pytest.mark.parametrize("bad", ["inf", "nan"])
def test_component_non_finite(tmp_path, table, key, bad):
    with pytest.raises(ConfigError, match=rf"{table}\.{key}: Input should be a finite number"):
        build(tmp_path, overrides=[f"{table}.{key}={bad}"])


@pytest.mark.parametrize("key", ["dt_s", "diverge_factor", "tolerance_px", "path_step_px"])
def test_run_non_finite(tmp_path, key):
    with pytest.raises(ConfigError, match=rf"run\.{key}: Input should be a finite number"):
        load_config(write(tmp_path, BASE_TOML + f"[run]\n{key} = inf\n"))


def test_every_builtin_config_rejects_inf_and_nan():
    # a project-wide rule: no built-in component needs an infinite parameter (None means "no limit")
    reg = default_registry()
    from uvservo.kinds import KINDS

    for kind in KINDS:
        for name in reg.names(kind.kind):
            cfg = reg.load(kind.kind, name).Config
            assert issubclass(cfg, ComponentConfig), (kind.kind, name)
            assert cfg.model_config.get("allow_inf_nan") is False, (kind.kind, name)
            for field, info in cfg.model_fields.items():
                default = info.default
                flat = default if isinstance(default, tuple) else (default,)
                for v in flat:
                    if isinstance(v, float):
                        assert math.isfinite(v), (kind.kind, name, field)
    for model in (ScenarioConfig, RunConfig):
        assert model.model_config.get("allow_inf_nan") is False


@pytest.mark.parametrize(
    "table, line, expected",
    [
        ("run", "max_iterations = true", r"run\.max_iterations: .*not a boolean"),
        ("run", "seed = false", r"run\.seed: .*not a boolean"),
        ("run", "dt_s = true", r"run\.dt_s: .*not a boolean"),
        ("scenario", "rotation_deg = [0, true, 0]", r"scenario\.rotation_deg: .*not a boolean"),
    ],
)
def test_bool_for_a_number_rejected(tmp_path, table, line, expected):
    with pytest.raises(ConfigError, match=expected):
        load_config(write(tmp_path, BASE_TOML + f"[{table}]\n{line}\n"))


@pytest.mark.parametrize(
    "override, expected",
    [
        ("camera.image_width_px=true", r"camera\.image_width_px: .*not a boolean"),
        ("estimator.health_patience=false", r"estimator\.health_patience: .*not a boolean"),
        ("control.gain=true", r"control\.gain: .*not a boolean"),
    ],
)
def test_bool_for_a_component_number_rejected(tmp_path, override, expected):
    with pytest.raises(ConfigError, match=expected):
        build(tmp_path, overrides=[override])


def test_bools_stay_accepted_for_bool_fields(tmp_path):
    cfg = load_config(write(tmp_path, BASE_TOML + "[run]\nrecord_jacobian = true\nprogress = false\n"))
    assert cfg.run.record_jacobian is True and cfg.run.progress is False
    p = build(tmp_path, overrides=["control.adaptive=true", "feature.name=epipolar", "feature.epipoles=false"])
    assert p.control.config.adaptive is True and p.feature.config.epipoles is False


@pytest.mark.parametrize("spelling", ["none", "None", "NONE", " none "])
def test_none_from_toml(tmp_path, spelling):
    p = build(tmp_path, f'[run]\nmax_explorations = "{spelling}"\ntolerance_px = "{spelling}"\n'
              f'[scenario]\npoints_m = "{spelling}"\n', overrides=None)
    assert p.run_config.max_explorations is None
    assert p.run_config.tolerance_px is None
    assert p.scenario.points_m is None
    p = Pipeline.from_config(
        parse_config({**{t: {"name": n} for t, n in _names().items()},
                      "estimator": {"name": "broyden", "health_max_relative_error": spelling}})
    )
    assert p.estimator.config.health_max_relative_error is None


def _names():
    return dict(robot="puma560", camera="pinhole", extractor="projected", feature="image-points",
                estimator="broyden", control="proportional")


def test_none_from_set(tmp_path):
    p = build(tmp_path, overrides=["estimator.health_max_relative_error=none", "run.max_explorations=none",
                                   "run.tolerance_px=None", "camera.principal_point_px=none"])
    assert p.estimator.config.health_max_relative_error is None
    assert p.run_config.max_explorations is None and p.run_config.tolerance_px is None
    assert p.camera.config.principal_point_px is None


def test_none_only_where_none_is_allowed(tmp_path):
    with pytest.raises(ConfigError, match=r"run\.max_iterations"):
        load_config(write(tmp_path, BASE_TOML + '[run]\nmax_iterations = "none"\n'))
    with pytest.raises(ConfigError, match=r"control\.gain"):
        build(tmp_path, overrides=["control.gain=none"])
    # a field whose value is the string "none" keeps it
    assert load_config(write(tmp_path, BASE_TOML + '[run]\npath = "none"\n')).run.path == "none"


def test_rules_documented():
    import uvservo.config as config

    for phrase in ('"none"', "finite", "boolean", "[-180, 180]"):
        assert phrase in config.__doc__
