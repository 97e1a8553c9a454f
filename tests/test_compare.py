"""uvservo compare: variants from --vary and --add, configs that follow a renamed component, figures and tables."""

import csv
import json
from pathlib import Path

import pytest

from uvservo.cli import main
from uvservo.config import read_toml
from uvservo.study.compare import PIPELINE_KEY, assemble, parse_vary, split_values, variants
from uvservo.study.tables import dump_toml
from uvservo.config import parse_config, tomllib
from uvservo.errors import ConfigError, UnknownComponentError

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "examples" / "configs"
FEATURES = ("trifocal", "epipolar", "homography", "image-points")
FIGURES = ("feature_error", "image_error", "camera_paths", "image_paths")


# ------------------------------------------------------------ values and variants


def test_values_split_at_top_level_commas_only():
    assert split_values("0, 0.05,0.5") == ["0", "0.05", "0.5"]
    assert split_values("[0,0,90],[0,0,170]") == ["[0,0,90]", "[0,0,170]"]
    assert split_values("'a,b',c") == ["'a,b'", "c"]
    for bad, message in (("[0,1", "unclosed bracket"), ("0]", "unbalanced"), ("a,,b", "empty value"), ("'a", "unclosed quote")):
        with pytest.raises(ConfigError, match=message):
            split_values(bad)


def test_vary_items_are_checked():
    assert parse_vary("control.beta=0,0.5") == ("control.beta", ["0", "0.5"])
    assert parse_vary(f"{PIPELINE_KEY}=a.toml,b.toml") == (PIPELINE_KEY, ["a.toml", "b.toml"])
    with pytest.raises(ConfigError, match="expects KEY=v1,v2"):
        parse_vary("feature.name")
    with pytest.raises(ConfigError, match="dotted config key .* got 'beta'"):
        parse_vary("beta=0,1")
    with pytest.raises(ConfigError, match="given twice: 0"):
        parse_vary("control.beta=0,0.5,0")


def test_variants_are_the_product_first_key_outermost_then_the_additions():
    vs = variants(["feature.name=trifocal,image-points", "control.beta=0,0.5"], [f"{PIPELINE_KEY}=x/pbvs_f.toml"])
    assert [v.label for v in vs] == [
        "feature.name=trifocal, control.beta=0",
        "feature.name=trifocal, control.beta=0.5",
        "feature.name=image-points, control.beta=0",
        "feature.name=image-points, control.beta=0.5",
        "pipeline=pbvs_f",
    ]
    assert vs[1].overrides == ("feature.name=trifocal", "control.beta=0.5") and vs[1].pipeline is None
    assert vs[4].pipeline == "x/pbvs_f.toml" and vs[4].overrides == ()
    assert vs[1].slug == "feature.name-trifocal_control.beta-0.5"
    with pytest.raises(ConfigError, match="--vary control.beta is given twice"):
        variants(["control.beta=0", "control.beta=1"])
    with pytest.raises(ConfigError, match="at least one --vary"):
        variants([])
    with pytest.raises(ConfigError, match="asked for twice"):
        variants(["control.beta=0,1"], ["control.beta=1"])


# ------------------------------------------------------------ assembling a variant's config


def test_a_renamed_component_drops_the_parameters_it_does_not_take():
    base = read_toml(CONFIGS / "reference_kinematic.toml")
    base["estimator"]["radius_rad"] = 0.2  # least-squares takes it, broyden does not
    data, dropped = assemble(base, ["estimator.name=broyden"])
    assert dropped == ["estimator.radius_rad"]
    assert data["estimator"] == {"name": "broyden", "health_max_relative_error": 1.0}  # broyden takes this one
    assert base["estimator"]["radius_rad"] == 0.2  # the base is not modified
    parse_config(data)
    # a key set along with the new name is the user's: kept, and refused by validation if wrong
    data, dropped = assemble(base, ["estimator.name=broyden", "estimator.radius_rad=0.1"])
    assert dropped == [] and data["estimator"]["radius_rad"] == 0.1
    # the same name again changes nothing
    assert assemble(base, ["estimator.name=least-squares"])[1] == []
    with pytest.raises(UnknownComponentError, match="Did you mean 'broyden'"):
        assemble(base, ["estimator.name=brodyen"])


def test_a_pipeline_value_replaces_components_and_run_and_keeps_the_base_scenario():
    base = read_toml(CONFIGS / "trifocal_f.toml")
    pipe = read_toml(CONFIGS / "ibvs_translation_b.toml")
    data, dropped = assemble(base, ["control.gain=0.3"], pipe)
    assert dropped == []
    assert data["scenario"] == base["scenario"] and data["scenario"]["rotation_deg"] == [0, 0, 170]
    assert data["feature"] == pipe["feature"] and data["estimator"] == pipe["estimator"] and data["run"] == pipe["run"]
    assert data["control"]["gain"] == 0.3


def test_toml_written_reads_back_equal():
    data = read_toml(CONFIGS / "reference_kinematic.toml")
    data["scenario"]["points_m"] = [[0.1, -0.2, 1.0], [1e-05, 0.3333333333333333, 2.0]]
    data["estimator"]["note"] = 'a "quoted" \\ text, \x7f\t\n, ü 𝛑'
    data["run"]["max_explorations"] = None
    text = dump_toml(data, "header line")
    assert text.startswith("# header line\n")
    back = tomllib.loads(text)
    data["run"]["max_explorations"] = "none"  # None is written as the config spelling of None
    assert back == data


# ------------------------------------------------------------ the command


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_compare_features_on_experiment_b_writes_figures_table_and_records(tmp_path, capsys):
    out = tmp_path / "cmp"
    code = main(["compare", str(CONFIGS / "trifocal_b.toml"), "--vary", "feature.name=" + ",".join(FEATURES), "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0, text
    for stem in FIGURES:
        for ext in ("png", "svg"):
            assert (out / "figures" / f"{stem}.{ext}").stat().st_size > 1000, (stem, ext)
    rows = _rows(out / "summary.csv")
    assert [r["variant"] for r in rows] == [f"feature.name={f}" for f in FEATURES]
    assert all(r["status"] == "converged" for r in rows), rows  # experiment B converges with every feature
    assert {"iterations", "explorations", "position_error_mm", "rotation_error_deg", "path_length_m", "max_retreat_mm",
            "points_stayed_in_view", "wall_time_s"} <= set(rows[0])
    assert "retreat (mm)" in text  # retreats in mm, as `uvservo run` gives them
    md = (out / "summary.md").read_text()
    assert "| variant | feature / estimator / control | status |" in md and "camera path (m)" in md
    assert "max retreat (mm)" in md and "retreat (m)" not in md
    assert md.count("| feature.name=") == 4
    for i, f in enumerate(FEATURES, 1):
        d = out / "variants" / f"{i:02d}_feature.name-{f}"
        summary = json.loads((d / "summary.json").read_text())
        assert summary["config"]["feature"]["name"] == f
        assert summary["iterations"] == int(rows[i - 1]["iterations"])
        assert float(rows[i - 1]["max_retreat_mm"]) == 1e3 * summary["max_retreat_m"]
        assert (d / "record.npz").is_file()
        # the variant's config.toml runs it again as it ran
        assert parse_config(tomllib.loads((d / "config.toml").read_text())).feature.name == f
    svg = (out / "figures" / "feature_error.svg").read_text()
    assert "iteration k" in svg and "feature.name=homography" in svg  # labelled axis, legend


def test_compare_pipelines_keep_the_scenario_of_the_base(tmp_path, capsys):
    out = tmp_path / "cmp"
    code = main([
        "compare", str(CONFIGS / "trifocal_b.toml"), "--vary", f"pipeline={CONFIGS / 'ibvs_translation_b.toml'}",
        "--add", "control.beta=0", "--set", "run.max_iterations=150", "--out", str(out), "--no-figures",
    ])
    assert code == 0, capsys.readouterr()
    rows = _rows(out / "summary.csv")
    assert [r["variant"] for r in rows] == ["pipeline=ibvs_translation_b", "control.beta=0"]
    assert rows[0]["components"] == "image-points / broyden / proportional"
    assert rows[1]["components"] == "trifocal / least-squares / proportional"
    first = json.loads((out / "variants" / "01_pipeline-ibvs_translation_b" / "summary.json").read_text())
    assert first["config"]["scenario"]["translation_m"] == [0.054, 0.054, -0.054]
    assert first["config"]["run"]["max_iterations"] == 150 and first["config"]["control"]["beta"] == 0.5
    assert not (out / "figures").exists()


@pytest.mark.skipif(
    not all((CONFIGS / f).is_file() for f in ("calibrated_ibvs_f.toml", "pbvs_f.toml")), reason="baseline configs absent"
)
def test_compare_runs_the_baseline_pipelines_on_f(tmp_path, capsys):
    out = tmp_path / "cmp"
    pipelines = ",".join(str(CONFIGS / f) for f in ("calibrated_ibvs_f.toml", "pbvs_f.toml"))
    code = main(["compare", str(CONFIGS / "trifocal_f.toml"), "--vary", "feature.name=trifocal", "--add",
                 f"pipeline={pipelines}", "--out", str(out), "--no-figures"])
    assert code == 0, capsys.readouterr()
    rows = _rows(out / "summary.csv")
    assert [r["variant"] for r in rows] == ["feature.name=trifocal", "pipeline=calibrated_ibvs_f", "pipeline=pbvs_f"]
    assert all(r["status"] for r in rows)


def test_a_bad_variant_fails_before_anything_runs(tmp_path, capsys):
    out = tmp_path / "cmp"
    code = main(["compare", str(CONFIGS / "trifocal_b.toml"), "--vary", "feature.name=trifocal,trifocl", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "Unknown projective feature 'trifocl'" in err and "Did you mean 'trifocal'" in err
    assert not (out / "variants").exists()
    code = main(["compare", str(CONFIGS / "trifocal_b.toml"), "--vary", "control.gian=0.1", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "control.gian" in err and "did you mean 'gain'" in err
    assert main(["compare", str(CONFIGS / "trifocal_b.toml"), "--vary", "pipeline=missing.toml", "--out", str(out)]) == 2
    assert "Pipeline file (--vary pipeline) 'missing.toml' does not exist" in capsys.readouterr().err
