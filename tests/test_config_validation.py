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


# ---------------------------------------------------------------- hostile input (issue 18: #9, #11, #15, #17)

import os
import signal
import stat
import sys
import threading

from uvservo.cli import main as cli_main
from uvservo.config import MAX_CONFIG_BYTES, MAX_NESTING, apply_overrides, read_toml


@pytest.fixture
def no_hang():
    """Fail, instead of hanging, when a read blocks for more than 10 s."""
    if not hasattr(signal, "SIGALRM") or threading.current_thread() is not threading.main_thread():
        yield
        return

    def fail(signum, frame):
        raise AssertionError("reading the config blocked")

    old = signal.signal(signal.SIGALRM, fail)
    signal.alarm(10)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


@pytest.mark.parametrize("depth", [MAX_NESTING + 1, 100_000])
def test_deeply_nested_file_is_a_config_error(tmp_path, depth):
    path = write(tmp_path, BASE_TOML + "[run]\nseed = " + "[" * depth + "]" * depth + "\n")
    with pytest.raises(ConfigError, match=rf"nests arrays or tables .*{MAX_NESTING}"):
        load_config(path)


def test_deeply_nested_dotted_key_in_a_file_is_a_config_error(tmp_path):
    for line in ("a" + ".a" * 100_000 + " = 1", "[a" + ".a" * 100_000 + "]", "[[a" + ".a" * 100_000 + "]]"):
        with pytest.raises(ConfigError, match=rf"line {BASE_TOML.count(chr(10)) + 1} nests tables more than"):
            load_config(write(tmp_path, BASE_TOML + line + "\n"))


def test_dots_in_values_and_comments_are_not_keys(tmp_path):
    text = BASE_TOML.replace('name = "broyden"', 'name = "broyden"  # ' + "." * 100) + "[scenario]\n#" + "a." * 50 + "\n"
    assert load_config(write(tmp_path, text)).estimator.name == "broyden"


def test_nesting_within_the_limit_is_read(tmp_path):
    depth = MAX_NESTING - 1  # the document itself is one level
    data = read_toml(write(tmp_path, "v = " + "[" * depth + "]" * depth + "\n"))
    assert isinstance(data["v"], list)


@pytest.mark.parametrize(
    "override",
    ["run.seed=" + "[" * 100_000 + "]" * 100_000, "run.seed=" + "[" * (MAX_NESTING + 1) + "]" * (MAX_NESTING + 1), "a" + ".a" * 100_000 + "=1"],
)
def test_deeply_nested_set_is_a_config_error(tmp_path, override):
    with pytest.raises(ConfigError, match=r"--set .*(nest|deep)"):
        load_config(write(tmp_path, BASE_TOML), [override][:1])


def test_deeply_nested_config_exits_2_from_the_command_line(tmp_path, capsys):
    path = write(tmp_path, BASE_TOML + "[run]\nseed = " + "[" * 100_000 + "]" * 100_000 + "\n")
    assert cli_main(["run", str(path)]) == 2
    assert cli_main(["run", str(write(tmp_path, BASE_TOML)), "--set", "run.seed=" + "[" * 100_000]) == 2
    err = capsys.readouterr().err
    assert "nests arrays or tables" in err and "Traceback" not in err


@pytest.mark.parametrize("elements", ["[27]", "[-1]", "[]", "[0, 5, 99]"])
def test_trifocal_elements_out_of_range_or_empty_is_a_config_error(tmp_path, elements):
    extra = BASE_TOML.replace('name = "image-points"', f'name = "trifocal"\nelements = {elements}')
    with pytest.raises(ConfigError, match=r"feature\.elements: .*0\.\.26"):
        Pipeline.from_config(load_config(write(tmp_path, extra)))


def test_trifocal_elements_in_range_are_accepted(tmp_path):
    extra = BASE_TOML.replace('name = "image-points"', 'name = "trifocal"\nelements = [0, 26, 5]')
    assert Pipeline.from_config(load_config(write(tmp_path, extra))).feature.config.elements == (0, 26, 5)


@pytest.mark.parametrize(
    "setting, pattern",
    [
        ("dt_s = 5e-324", r"run\.dt_s: .*must lie in \[1e-06, 3600\] seconds \(every command .*got 5e-324"),
        ("dt_s = 1e300", r"run\.dt_s: .*must lie in \[1e-06, 3600\] seconds"),
        ("dt_s = 0", r"run\.dt_s: .*must lie in \[1e-06, 3600\] seconds"),
        ("exploration_step_rad = 5e-324", r"run\.exploration_step_rad: .*must lie in \[1e-09, 1\] rad \(the Jacobian"),
        ("exploration_step_rad = 10.0", r"run\.exploration_step_rad: .*must lie in \[1e-09, 1\] rad"),
        ("noise_dither_rad = 5e-324", r"run\.noise_dither_rad: .*must lie in \[1e-09, 1\] rad"),
        ("teach_baseline_rad = 7.0", r"run\.teach_baseline_rad: Input should be less than or equal to 1"),
        ("diverge_factor = 1e300", r"run\.diverge_factor: Input should be less than or equal to"),
        ("max_iterations = 1000000000000", r"run\.max_iterations: Input should be less than or equal to"),
    ],
)
def test_settings_that_scale_commands_are_bounded(tmp_path, setting, pattern):
    with pytest.raises(ConfigError, match=pattern):
        load_config(write(tmp_path, BASE_TOML + f"[run]\n{setting}\n"))


def test_bounds_are_in_the_field_descriptions():
    assert "[1e-06, 3600]" in RunConfig.model_fields["dt_s"].description
    assert "[1e-09, 1] rad" in RunConfig.model_fields["exploration_step_rad"].description


def test_bounded_settings_keep_every_value_in_use(tmp_path):
    cfg = load_config(
        write(tmp_path, BASE_TOML + "[run]\ndt_s = 0.001\nexploration_step_rad = 0.05\nteach_baseline_rad = 0\n")
    )
    assert (cfg.run.dt_s, cfg.run.exploration_step_rad, cfg.run.teach_baseline_rad) == (0.001, 0.05, 0.0)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_fifo_is_refused_without_blocking(tmp_path, no_hang):
    fifo = tmp_path / "c.toml"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match="is a FIFO .*regular file"):
        load_config(fifo)


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="no /dev/zero here")
def test_device_is_refused_without_reading_it(no_hang):
    with pytest.raises(ConfigError, match="'/dev/zero' is a character device"):
        load_config("/dev/zero")


def test_regular_file_turned_into_a_fifo_is_refused_after_opening(tmp_path, monkeypatch, no_hang):
    # the path is a FIFO by the time it is opened: O_NONBLOCK keeps open() from waiting, fstat refuses it
    if not hasattr(os, "mkfifo"):
        pytest.skip("no FIFOs here")
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    real_stat = os.stat
    regular = real_stat(write(tmp_path, BASE_TOML))
    monkeypatch.setattr(os, "stat", lambda p, *a, **k: regular if str(p) == str(fifo) else real_stat(p, *a, **k))
    with pytest.raises(ConfigError, match="is a FIFO"):
        read_toml(fifo)


def test_oversized_file_is_refused(tmp_path):
    path = tmp_path / "big.toml"
    with open(path, "wb") as f:
        f.write(BASE_TOML.encode())
        f.write(b"#" * (MAX_CONFIG_BYTES + 1))
    with pytest.raises(ConfigError, match="larger than 4 MiB"):
        load_config(path)


def test_utf8_bom_is_named(tmp_path):
    with pytest.raises(ConfigError, match="UTF-8 byte-order mark"):
        load_config(write(tmp_path, b"\xef\xbb\xbf" + BASE_TOML.encode()))


@pytest.mark.parametrize("value", ["0.3\nrun.seed=5", "0.3\r\n", "0.3\rx"])
def test_set_value_with_a_line_break_is_an_error(tmp_path, value):
    with pytest.raises(ConfigError, match=r"--set 'control.gain': the override holds a line break"):
        load_config(write(tmp_path, BASE_TOML), [f"control.gain={value}"])
    with pytest.raises(ConfigError, match="line break"):
        apply_overrides({}, [f"control.gain={value}"])


def test_misspelt_alias_gets_a_suggestion(tmp_path):
    with pytest.raises(ConfigError, match=r"control\.lamda: unknown key 'lamda'; did you mean 'lambda'\?"):
        build(tmp_path, overrides=["control.lamda=0.3"])
