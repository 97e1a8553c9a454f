"""The uvservo command line: list, run, exit codes and messages."""

import json
from pathlib import Path

from uvservo.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "configs"

def _config(tmp_path, text_patch=None, robot="free-camera"):
    text = (EXAMPLES / "ibvs_translation_b.toml").read_text().replace('name = "puma560"', f'name = "{robot}"')
    if text_patch:
        text = text_patch(text)
    path = tmp_path / "config.toml"
    path.write_text(text)
    return path

def test_list_shows_all_six_kinds(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for kind in ("robots", "cameras", "feature_extractors", "projective_features", "jacobian_estimators", "control_laws"):
        assert f"{kind}:" in out
    assert "puma560" in out and "[uvservo]" in out

def test_run_converges_exit_0_and_writes_outputs(tmp_path, capsys):
    out_dir = tmp_path / "out"
    code = main(["run", str(_config(tmp_path)), "--out", str(out_dir), "--set", "run.progress=false"])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "status          converged" in text
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["converged"] is True and summary["status"] == "converged"
    assert summary["final_position_error_m"] < 1e-3
    assert (out_dir / "record.npz").exists()

def test_not_converged_exits_1_with_status(tmp_path, capsys):
    code = main(["run", str(_config(tmp_path)), "--set", "run.max_iterations=2"])
    assert code == 1
    assert "max_iterations" in capsys.readouterr().out

def test_misspelt_key_exits_2_and_names_it(tmp_path, capsys):
    path = _config(tmp_path, lambda t: t.replace("gain = 0.2", "gian = 0.2"))
    assert main(["run", str(path)]) == 2
    err = capsys.readouterr().err
    assert "control.gian" in err and "did you mean 'gain'" in err and "control law 'proportional'" in err

def test_misspelt_run_key_via_set_exits_2(tmp_path, capsys):
    assert main(["run", str(_config(tmp_path)), "--set", "run.max_iteraions=3"]) == 2
    assert "run.max_iteraions" in capsys.readouterr().err

def test_unknown_component_exits_2_with_suggestion(tmp_path, capsys):
    path = _config(tmp_path, lambda t: t.replace('name = "broyden"', 'name = "brodyen"'))
    assert main(["run", str(path)]) == 2
    err = capsys.readouterr().err
    assert "Unknown jacobian estimator 'brodyen'" in err and "Did you mean 'broyden'?" in err

def test_usage_errors_exit_2(tmp_path, capsys):
    assert main([]) == 2
    assert main(["run", str(tmp_path / "missing.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err

def test_console_script_is_declared():
    import importlib.metadata as md

    scripts = {ep.name: ep.value for ep in md.entry_points(group="console_scripts")}
    assert scripts.get("uvservo") == "uvservo.cli:main"


def test_describe_lists_parameters_with_defaults(capsys):
    assert main(["describe", "jacobian_estimators", "least-squares"]) == 0
    out = capsys.readouterr().out
    assert "radius_rad" in out and "default 0.1" in out and "neighbourhood radius" in out
    assert main(["describe", "run"]) == 0
    assert "tolerance_px" in capsys.readouterr().out
    assert main(["describe", "jacobian_estimators", "brodyen"]) == 2
    assert "Did you mean 'broyden'?" in capsys.readouterr().err


def test_lambda_is_an_alias_of_the_gain_in_toml_and_with_set(tmp_path, capsys):
    import uvservo

    as_lambda = _config(tmp_path, lambda t: t.replace("gain = 0.2", "lambda = 0.3"))
    config = uvservo.load_config(as_lambda)
    assert uvservo.Pipeline.from_config(config).control.config.gain == 0.3
    # --set on a file that gives no gain
    no_gain = tmp_path / "no_gain.toml"
    no_gain.write_text(as_lambda.read_text().replace("lambda = 0.3\n", ""))
    pipeline = uvservo.Pipeline.from_config(uvservo.load_config(no_gain, ["control.lambda=0.25"]))
    assert pipeline.control.config.gain == 0.25
    # the recorded config says gain
    assert pipeline.resolved_config()["control"]["gain"] == 0.25 and "lambda" not in pipeline.resolved_config()["control"]
    # both names at once is an error naming both, from the CLI too
    assert main(["run", str(_config(tmp_path)), "--set", "control.lambda=0.3"]) == 2
    err = capsys.readouterr().err
    assert "'gain'" in err and "'lambda'" in err and "not both" in err


def test_describe_lists_literal_choices_and_documents_every_scenario_field(capsys):
    from uvservo.config import ScenarioConfig

    assert main(["describe", "scenario"]) == 0
    out = capsys.readouterr().out
    assert "one of 'camera', 'target'" in out
    for name, field in ScenarioConfig.model_fields.items():
        assert name in out and field.description, name
    assert "'xyz'" in out and "initial camera frame" in out
    assert main(["describe", "run"]) == 0
    assert "one of 'central', 'forward'" in capsys.readouterr().out
    assert main(["describe", "control_laws", "proportional"]) == 0
    out = capsys.readouterr().out
    assert "also accepted as 'lambda'" in out and "one of 'clamp', 'scale'" in out


def test_reproduce_and_plot_are_commands(capsys):
    for command in ("reproduce", "plot"):
        assert main([command, "--help"]) == 0
        assert "usage: uvservo " + command in capsys.readouterr().out


def test_the_header_echoes_the_set_values_and_the_summary_keeps_one_unit_per_quantity(tmp_path, capsys):
    import re

    code = main(["run", str(_config(tmp_path)), "--set", "run.progress=false", "--set", "control.gain=0.3"])
    out = capsys.readouterr().out
    assert code == 0, out
    lines = out.splitlines()
    assert lines[0].startswith("uvservo run ")
    assert "  --set           run.progress=false" in lines[1:3] and "  --set           control.gain=0.3" in lines[1:3]
    summary = {line[2:17].strip(): line[17:] for line in lines if line.startswith("  ")}
    assert summary["position error"].endswith(" mm") and summary["max retreat"].endswith(" mm")
    assert summary["rotation error"].endswith(" deg") and " px" in summary["image error"]
    assert not re.search(r"\d m\b", out)  # no length in metres beside the millimetres


def test_list_follows_the_table_of_kinds(capsys):
    from uvservo.kinds import KINDS

    assert main(["list"]) == 0
    headers = [line[:-1] for line in capsys.readouterr().out.splitlines() if not line.startswith(" ")]
    assert headers == [k.kind for k in KINDS]


def test_the_study_commands_come_from_uvservo_study_and_only_when_asked_for():
    import subprocess
    import sys

    code = ("import contextlib, io, sys, uvservo.cli as c\n"
            "with contextlib.redirect_stdout(io.StringIO()): c.main(['list'])\n"
            "print(any(m.startswith('uvservo.study') for m in sys.modules))\n"
            "with contextlib.redirect_stdout(io.StringIO()) as out: c.main(['--help'])\n"
            "print(all(n in out.getvalue() for n in ('reproduce', 'compare', 'sweep')))\n"
            "print('uvservo.study.commands' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.split() == ["False", "True", "True"], out.stdout + out.stderr
    from uvservo.cli import build_parser
    from uvservo.study import commands

    parser = build_parser()
    for name in ("reproduce", "compare", "sweep"):
        assert parser.parse_args([name, "x.toml"] if name != "reproduce" else [name]).func.__module__ == commands.__name__
