"""uvservo sweep: the sweep file's validation, identical rows whatever runs them, resume, and one trial run again."""

import json
import shlex
from pathlib import Path

import numpy as np
import pytest

from uvservo.cli import main
from uvservo.errors import ConfigError, RegistryError
from uvservo.math.goals import sample_goals
from uvservo.study.plan import Sweep, load_sweep, trial_seed
from uvservo.study.report import ROW_FIELDS, judge, read_trials_csv
from uvservo.study.spec import CriteriaSpec, parse_sweep
from uvservo.study.sweep import run_sweep

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "examples" / "sweeps" / "small.toml"
BASE = (ROOT / "examples" / "configs" / "reference_kinematic.toml").as_posix()


def _without_wall_time(rows):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


def _write(tmp_path, text, name="sweep.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


VALID = f"""
base = "{BASE}"
[scenarios]
count = 2
[methods.a]
"""


# ------------------------------------------------------------ the sweep file


@pytest.mark.parametrize(
    "text, expected",
    [
        (VALID.replace("[methods.a]", "[methds.a]"), "methds: unknown key 'methds'; did you mean 'methods'?"),
        (VALID + 'sett = ["control.gain=0.3"]\n', "methods.a.sett: unknown key 'sett'; did you mean 'set'? Expected one of: config, description, set"),
        (VALID.replace("count = 2", "count = 2\nroll_deg = [0, 190]"), "scenarios.roll_deg: Value error, expected [low, high] with 0 <= low <= high within [0, 180] degrees"),
        (VALID.replace("count = 2", "count = 2\ntilt_deg = [30, 10]"), "scenarios.tilt_deg"),
        (VALID.replace("count = 2", "count = 2\ntranslation_m = [[0.1, -0.1], [0, 0], [0, 0]]"), "the x range is [0.1, -0.1]"),
        (VALID.replace("count = 2", "rolls = 3"), "scenarios.count: required key is missing (number of scenarios, at most a million)"),
        (VALID.replace("count = 2", "count = true"), "scenarios.count: Value error, expected a number, not a boolean"),
        (VALID.replace("count = 2", "count = 0"), "scenarios.count: Input should be greater than 0"),
        (VALID + "[conditions]\noutlier_fraction = [0, 1.5]\n", "conditions.outlier_fraction: Value error, every outlier fraction must lie in [0, 1); got 1.5"),
        (VALID + "[conditions]\nnoise_std_px = [-1]\n", "conditions.noise_std_px: Value error, every noise level must be >= 0 px"),
        (VALID + "[criteria]\nmax_retreat_m = -1\n", "criteria.max_retreat_m: Input should be greater than 0"),
        (VALID + "[report]\nroll_bins_deg = [0, 90, 45]\n", "report.roll_bins_deg: Value error, expected at least two increasing edges"),
        (VALID.replace("[methods.a]", '[methods."a b"]'), "methods: Value error, method names are used in trial IDs"),
        (VALID + 'set = ["gain"]\n', "methods.a.set: Value error, expected 'table.key=value' items"),
        (f'base = "{BASE}"\n[scenarios]\ncount = 2\n[methods]\n', "methods: Value error, expected at least one method"),
    ],
)
def test_sweep_file_errors_name_the_key_and_what_was_expected(tmp_path, text, expected):
    with pytest.raises(ConfigError) as err:
        load_sweep(_write(tmp_path, text))
    assert expected in str(err.value), str(err.value)
    assert f"Invalid sweep file '{tmp_path / 'sweep.toml'}'" in str(err.value)


def test_sweep_errors_found_when_assembled_name_the_method(tmp_path, capsys):
    with pytest.raises(ConfigError, match="Base config \\(base\\) '.*nowhere.toml' does not exist"):
        load_sweep(_write(tmp_path, VALID.replace(BASE, "nowhere.toml")))
    with pytest.raises(ConfigError, match="Config of method 'a' '.*b.toml' does not exist"):
        load_sweep(_write(tmp_path, VALID + 'config = "b.toml"\n'))
    with pytest.raises(RegistryError, match="method 'a': Unknown jacobian estimator 'brodyen'. Did you mean 'broyden'"):
        load_sweep(_write(tmp_path, VALID + 'set = ["estimator.name=brodyen"]\n'))
    sweep = load_sweep(_write(tmp_path, VALID + 'set = ["control.gian=0.3"]\n'))
    with pytest.raises(ConfigError, match="method 'a':(.|\n)*control.gian: unknown key 'gian'; did you mean 'gain'"):
        sweep.validate()
    path = _write(tmp_path, VALID + "[conditions]\nnoise_std_px = [0, 0.5]\n")
    text = path.read_text().replace('[methods.a]', '[methods.a]\nset = ["camera.name=pybullet-camera"]')
    path.write_text(text)
    code = main(["sweep", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "method 'a' under condition 0 (noise 0 px)" in err and "noise_std_px" in err
    with pytest.raises(ConfigError, match="cannot be drawn|in view after"):
        load_sweep(_write(tmp_path, VALID.replace("count = 2", "count = 2\nmargin_px = 480\nmax_attempts = 20")))


def test_criteria_judge_every_bound():
    c = CriteriaSpec()
    ok = dict(status="converged", points_left_image=False, max_retreat_m=0.01, final_position_error_m=1e-4, final_rotation_error_deg=0.01)
    assert judge(ok, c) == ""
    assert judge({**ok, "status": "joint_limit"}, c) == "joint_limit"
    assert judge({**ok, "points_left_image": True}, c) == "converged, points left the image"
    assert judge({**ok, "max_retreat_m": 0.3}, c) == "converged, retreat >= 0.25 m"
    assert judge({**ok, "final_position_error_m": 0.006}, c) == "converged, position error > 5 mm"
    assert judge({**ok, "final_rotation_error_deg": 0.6}, c) == "converged, rotation error > 0.5 deg"
    assert judge({**ok, "final_rotation_error_deg": None}, c) == "converged, rotation error > 0.5 deg"
    lifted = CriteriaSpec(points_in_view=False, max_retreat_m="none", max_position_error_m="none", max_rotation_error_deg="none")
    assert judge({**ok, "points_left_image": True, "max_retreat_m": 9.0, "final_position_error_m": 1.0}, lifted) == ""
    assert c.describe() == (
        "converged, every point in view throughout, retreat < 0.25 m, final position error <= 5 mm, final rotation error <= 0.5 deg"
    )


# ------------------------------------------------------------ scenarios, seeds and trial IDs


def test_sampler_ranges_keep_the_goals_of_the_current_callers():
    # these are the goals sample_goals drew before it took lower bounds (min_roll_deg, min_tilt_deg)
    g = sample_goals(3, seed=0)
    np.testing.assert_allclose(g.roll_deg, [49.3062074357, 38.3888792762, -72.1037194065], rtol=0, atol=1e-7)
    np.testing.assert_allclose(g.tilt_deg, [17.0668947528, 10.3633801007, 15.1634004833], rtol=0, atol=1e-7)
    same = sample_goals(3, seed=0, min_roll_deg=0.0, min_tilt_deg=0.0)
    np.testing.assert_array_equal(same.rotation_deg, g.rotation_deg)
    banded = sample_goals(200, seed=4, min_roll_deg=150.0, max_roll_deg=180.0, min_tilt_deg=5.0, max_tilt_deg=10.0)
    assert np.all(np.abs(banded.roll_deg) >= 150.0) and np.all(np.abs(banded.roll_deg) <= 180.0)
    assert np.any(banded.roll_deg > 0) and np.any(banded.roll_deg < 0)
    assert np.all((banded.tilt_deg >= 5.0 - 1e-9) & (banded.tilt_deg <= 10.0 + 1e-9))
    with pytest.raises(ValueError, match="min_roll_deg must be in \\[0, max_roll_deg = 90"):
        sample_goals(1, seed=0, min_roll_deg=100.0, max_roll_deg=90.0)


def test_trials_are_seeded_from_the_sweep_seed_and_keep_their_ids_when_the_sweep_grows(tmp_path):
    assert trial_seed(0, 3, 1) == trial_seed(0, 3, 1) != trial_seed(1, 3, 1)
    assert trial_seed(0, 3, 0) != trial_seed(0, 4, 0)
    two = load_sweep(SMALL)
    bigger = Sweep(parse_sweep({**_spec_dict(two), "scenarios": {**_spec_dict(two)["scenarios"], "count": 3}}), SMALL)
    assert [t.id for t in two.trials()] == ["s00000-c0-reference", "s00000-c0-broyden", "s00001-c0-reference", "s00001-c0-broyden"]
    assert bigger.trials()[:4] == two.trials()
    assert len(bigger.trials()) == 6
    t = two.trials()
    assert t[0].seed == t[1].seed != t[2].seed  # the methods of one scenario see the same draws
    with pytest.raises(ConfigError, match="no trial 's00009-c0-reference'.*scenario < 2"):
        two.trial("s00009-c0-reference")


def _spec_dict(sweep):
    return sweep.spec.model_dump(mode="json", exclude_defaults=False)


# ------------------------------------------------------------ running


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    outcome = run_sweep(load_sweep(SMALL), out)
    return out, outcome


def test_a_tiny_sweep_writes_its_rows_summary_and_figures(serial):
    out, outcome = serial
    assert outcome.complete and outcome.ran == 4 and not outcome.interrupted
    rows = read_trials_csv(out / "trials.csv")
    assert [r["trial"] for r in rows] == ["s00000-c0-reference", "s00000-c0-broyden", "s00001-c0-reference", "s00001-c0-broyden"]
    assert list(rows[0]) == list(ROW_FIELDS)
    assert all(r["status"] == "converged" and r["success"] == "true" for r in rows), rows
    for r in rows:
        summary = json.loads((out / "trials" / r["trial"] / "summary.json").read_text())
        assert summary["sweep"]["trial"] == r["trial"] and summary["iterations"] == int(r["iterations"])
        assert not (out / "trials" / r["trial"] / "record.npz").exists()  # records only with --records
    md = (out / "summary.md").read_text()
    assert "**Success**: converged, every point in view throughout, retreat < 0.25 m" in md
    assert "| reference | as configured | 2 | 0 | 2 | **100.0 %** |" in md
    assert "## Success by |roll| (deg)" in md
    stats = json.loads((out / "summary.json").read_text())["methods"]
    assert [s["method"] for s in stats] == ["reference", "broyden"] and all(s["success_rate"] == 1.0 for s in stats)
    for stem in ("success_by_roll", "iterations_by_roll"):
        assert (out / "figures" / f"{stem}.png").is_file() and (out / "figures" / f"{stem}.svg").is_file()
    assert "success rate (%)" in (out / "figures" / "success_by_roll.svg").read_text()
    assert (out / "methods" / "broyden.toml").read_text().count('name = "broyden"') == 1


def test_rows_are_identical_with_one_or_two_processes_and_on_dask(serial, tmp_path, capsys):
    reference = _without_wall_time(read_trials_csv(serial[0] / "trials.csv"))
    code = main(["sweep", str(SMALL), "--workers", "2", "--out", str(tmp_path / "two"), "--no-figures", "--records"])
    assert code == 0, capsys.readouterr().err
    assert _without_wall_time(read_trials_csv(tmp_path / "two" / "trials.csv")) == reference
    assert (tmp_path / "two" / "trials" / "s00000-c0-broyden" / "record.npz").is_file()
    pytest.importorskip("distributed")
    outcome = run_sweep(load_sweep(SMALL), tmp_path / "dask", workers=2, dask_local=True, figures=False)
    assert outcome.complete
    assert _without_wall_time(read_trials_csv(tmp_path / "dask" / "trials.csv")) == reference


def test_an_interrupted_sweep_keeps_what_finished_and_resumes(serial, tmp_path):
    out = tmp_path / "resume"
    sweep = load_sweep(SMALL)
    first = run_sweep(sweep, out, limit=1, figures=False)
    assert first.ran == 1 and not first.complete

    def ctrl_c_after_the_second(row):
        if row["trial"] == "s00000-c0-broyden":
            raise KeyboardInterrupt

    second = run_sweep(sweep, out, on_result=ctrl_c_after_the_second, figures=False)
    assert second.interrupted and second.done_before == 1 and second.ran == 1 and len(second.rows) == 2
    kept = {t: (out / "trials" / t / "summary.json").read_text() for t in ("s00000-c0-reference", "s00000-c0-broyden")}
    third = run_sweep(sweep, out, figures=False)
    assert third.done_before == 2 and third.ran == 2 and third.complete
    for t, text in kept.items():  # finished trials are not run again
        assert (out / "trials" / t / "summary.json").read_text() == text
    assert _without_wall_time(read_trials_csv(out / "trials.csv")) == _without_wall_time(read_trials_csv(serial[0] / "trials.csv"))
    # a changed method runs its trials again, and only those
    changed = Sweep(sweep.spec.model_copy(update={"methods": {
        "reference": sweep.spec.methods["reference"],
        "broyden": sweep.spec.methods["broyden"].model_copy(update={"set": ("estimator.name=broyden", "control.gain=0.25")}),
    }}), SMALL)
    fourth = run_sweep(changed, out, figures=False)
    assert fourth.done_before == 2 and fourth.ran == 2


def test_one_trial_run_again_reproduces_its_row_and_its_command_does_too(serial, tmp_path, capsys):
    out, _ = serial
    trial = "s00001-c0-broyden"
    assert main(["sweep", str(SMALL), "--out", str(out), "--trial", trial]) == 0
    text = capsys.readouterr().out
    assert "stored row      reproduced: every field but the wall time is identical" in text
    command = next(line for line in text.splitlines() if "the same run" in line).split("the same run", 1)[1].strip()
    argv = shlex.split(command)
    assert argv[:3] == ["uvservo", "run", "examples/configs/reference_kinematic.toml"] or argv[2].endswith("reference_kinematic.toml")
    assert main([*argv[1:], "--out", str(tmp_path / "run")]) == 0
    capsys.readouterr()
    again = json.loads((tmp_path / "run" / "summary.json").read_text())
    row = next(r for r in read_trials_csv(out / "trials.csv") if r["trial"] == trial)
    for key in ("status", "iterations", "explorations", "final_position_error_m", "final_rotation_error_deg", "max_retreat_m",
                "final_feature_error", "final_image_error_px"):
        assert str(again[key]) == row[key] or repr(again[key]) == row[key], key
    assert (out / "reruns" / trial / "record.npz").is_file()


def test_a_method_that_drops_keys_is_run_again_from_its_written_config(tmp_path, capsys):
    base = tmp_path / "base.toml"
    base.write_text(Path(BASE).read_text().replace("health_max_relative_error = 1.0", "health_max_relative_error = 1.0\nradius_rad = 0.2"))
    path = _write(tmp_path, f"""
base = "base.toml"
[scenarios]
count = 1
roll_deg = [0, 30]
tilt_deg = [0, 5]
translation_m = [[0, 0.02], [0, 0.02], [0, 0.05]]
[methods.rls]
set = ["estimator.name=rls", "run.max_iterations=200"]
""")
    sweep = load_sweep(path)
    assert sweep.methods["rls"].dropped == ("estimator.radius_rad",)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--no-figures"]) == 0
    capsys.readouterr()
    trial = sweep.trials()[0]
    argv = shlex.split(sweep.command(trial, out))
    assert argv[2] == str(out / "methods" / "rls.toml")
    assert main([*argv[1:], "--out", str(tmp_path / "run")]) in (0, 1)
    again = json.loads((tmp_path / "run" / "summary.json").read_text())
    row = read_trials_csv(out / "trials.csv")[0]
    assert row["status"] == again["status"] and row["iterations"] == str(again["iterations"])
    assert row["final_feature_error"] == repr(again["final_feature_error"])


def test_the_docs_describe_every_key_of_the_sweep_file_and_every_column():
    from uvservo.study.spec import ConditionsSpec, MethodSpec, ReportSpec, ScenariosSpec, SweepSpec

    text = (ROOT / "docs" / "sweeps.md").read_text()
    for model in (SweepSpec, ScenariosSpec, ConditionsSpec, MethodSpec, CriteriaSpec, ReportSpec):
        tables = {"scenarios", "conditions", "methods", "criteria", "report"} if model is SweepSpec else set()
        missing = [name for name in model.model_fields if name not in tables and f"| `{name}` |" not in text]
        missing += [name for name in tables if f"`[{name}]`" not in text and f"`[{name}.<name>]`" not in text]
        assert not missing, f"docs/sweeps.md does not describe {model.__name__} keys {missing}"
    import re

    spelt = {re.sub(r"_[xyz]_", "_{x,y,z}_", c) for c in ROW_FIELDS}  # rotation_{x,y,z}_deg stands for three columns
    missing = [c for c in sorted(spelt) if f"`{c}`" not in text]
    assert not missing, f"docs/sweeps.md does not describe the trials.csv columns {missing}"


# ------------------------------------------------------------ any document


def _documents():
    """Sweep documents, each key mostly valid and now and then anything at all."""
    from hypothesis import strategies as st

    leaf = st.one_of(
        st.integers(-3, 6), st.floats(-400, 400, allow_nan=False), st.booleans(), st.sampled_from(["none", "", "camera", "x=1"]),
    )
    anything = st.recursive(leaf, lambda inner: st.lists(inner, max_size=4), max_leaves=8)

    def mostly(good):  # nine times in ten a valid value
        return st.integers(0, 9).flatmap(lambda k: good if k else anything)

    pair = st.lists(st.floats(0, 200, allow_nan=False), min_size=2, max_size=2).map(sorted)
    scenarios = st.fixed_dictionaries(
        {"count": mostly(st.integers(1, 3))},
        optional={
            "roll_deg": mostly(pair),
            "tilt_deg": mostly(pair.map(lambda p: [v / 10 for v in p])),
            "translation_m": mostly(st.lists(pair.map(lambda p: [v / 1000 - 0.1 for v in p]), min_size=3, max_size=3)),
            "pivot": mostly(st.sampled_from(["camera", "target"])),
            "margin_px": mostly(st.floats(0, 100)),
            "rolls": anything,
        },
    )
    conditions = st.fixed_dictionaries({}, optional={
        "noise_std_px": mostly(st.lists(st.floats(0, 2), min_size=1, max_size=2)),
        "outlier_fraction": mostly(st.lists(st.floats(0, 0.5), min_size=1, max_size=2)),
        "noise": anything,
    })
    criteria = st.fixed_dictionaries({}, optional={
        "points_in_view": mostly(st.booleans()),
        "max_retreat_m": mostly(st.one_of(st.floats(0.01, 1), st.just("none"))),
        "max_position_error_m": mostly(st.floats(0.001, 0.1)),
    })
    method = st.fixed_dictionaries({}, optional={
        "set": mostly(st.lists(st.sampled_from(["control.gain=0.3", "estimator.name=broyden", "run.max_iterations=5"]), max_size=2)),
        "description": mostly(st.text(max_size=5)),
        "sett": anything,
    })
    return st.fixed_dictionaries(
        {
            "scenarios": mostly(scenarios),
            "methods": st.dictionaries(st.sampled_from(["a", "ok-1", "b c"]), mostly(method), min_size=1, max_size=2),
        },
        optional={
            "conditions": mostly(conditions),
            "criteria": mostly(criteria),
            "report": mostly(st.fixed_dictionaries({"roll_bins_deg": mostly(st.lists(st.floats(0, 180), min_size=2, max_size=4))})),
            "seed": mostly(st.integers(0, 5)),
            "title": mostly(st.text(max_size=8)),
        },
    )


def test_any_sweep_document_is_read_or_refused_with_a_config_error():
    from hypothesis import HealthCheck, given, settings

    from uvservo.study.tables import dump_toml

    @given(doc=_documents())
    @settings(derandomize=True, max_examples=80, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
    def check(doc):
        doc = {"base": BASE, **doc}
        try:
            text = dump_toml({k: v for k, v in doc.items() if not isinstance(v, dict)}) + "\n" + dump_toml(
                {k: v for k, v in doc.items() if isinstance(v, dict) and k != "methods"}
            )
            text += "".join(f"\n[methods.{json.dumps(n)}]\n" + dump_toml(m) if isinstance(m, dict) else "" for n, m in (doc.get("methods") or {}).items())
        except ConfigError:
            return
        import tempfile

        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "s.toml"
            path.write_text(text)
            try:
                sweep = load_sweep(path)
            except ConfigError as err:
                assert str(err), text
                return
            assert len(sweep.trials()) == len(sweep.goals) * len(sweep.conditions) * len(sweep.methods)

    check()


@pytest.mark.parametrize("n, size, workers", [(0, 8, 2), (1, 8, 2), (10, 1, 2), (1000, 8, 2), (333, 5, 3), (50, 1, 1)])
def test_chunks_hold_every_trial_once_in_order_and_shrink_toward_the_end(n, size, workers):
    from uvservo.study.sweep import chunks as make_chunks

    chunks = make_chunks(list(range(n)), size, workers)
    assert [i for c in chunks for i in c] == list(range(n))
    sizes = [len(c) for c in chunks]
    assert all(1 <= s <= size for s in sizes) and sizes == sorted(sizes, reverse=True)
    if n >= 8 * workers:
        assert sizes[-8 * workers :] == [1] * (8 * workers)  # the workers finish within a trial of each other


def test_the_record_summary_reads_the_steps_at_once_as_it_did_one_by_one():
    from uvservo.record import ServoRecord
    from uvservo.sim.evaluation import max_retreat

    rng = np.random.default_rng(3)
    for hidden in (False, True):
        points = [rng.normal(500.0, 100.0, (6, 2)) for _ in range(40)]
        if hidden:
            points[17][4] = np.nan
        times = [float(t) for t in rng.uniform(1e-4, 1e-3, 40)] + [float("nan")]
        record = ServoRecord(points=points, step_time_s=times)
        assert record.points_left_image == bool(any(np.any(~np.isfinite(p)) for p in points)) == hidden
        assert record.mean_step_time_s == float(np.mean([t for t in times if np.isfinite(t)]))
    assert not ServoRecord().points_left_image and np.isnan(ServoRecord().mean_step_time_s)
    ragged = ServoRecord(points=[np.zeros((6, 2)), np.full((5, 2), np.nan)])
    assert ragged.points_left_image
    poses = [np.eye(4) + 0.05 * rng.normal(size=(4, 4)) for _ in range(30)]
    goal, target = np.eye(4), rng.normal(0.0, 0.2, (6, 3)) + [0.0, 0.0, 1.0]
    c = target.mean(axis=0)
    d = np.linalg.norm(np.array([T[:3, 3] for T in poses]) - c, axis=1)
    assert max_retreat(poses, goal, target) == float(max(0.0, d.max() - max(d[0], float(np.linalg.norm(goal[:3, 3] - c)))))
