"""uvservo reproduce: the paper's experiments, figures, the summary table, resuming."""

import csv
import io
import json
from pathlib import Path

import pytest

import uvservo
from uvservo.cli import main
from uvservo.study.reproduce import EXPERIMENTS, NU_ESTIMATORS, ROBOTS, experiments, reproduce

pytest.importorskip("matplotlib")

CONFIGS = Path(__file__).resolve().parents[1] / "examples" / "configs"


def _csv(out):
    return {row["key"]: row for row in csv.DictReader(io.StringIO((out / "summary.csv").read_text()))}


def test_experiments_are_the_papers():
    keys = [e.key for e in experiments()]
    assert keys[:9] == ["B", "C", "D", "D_beta0.1", "D_beta0.9", "D_beta0.9_fast", "E", "F", "F_beta0"][:9]
    assert {"F_beta1", *(f"nu_{n}" for n in NU_ESTIMATORS)} <= set(keys)
    assert set(NU_ESTIMATORS) == {"least-squares", "robust", "broyden", "rls", "kalman"}
    # D pivots on the target: its config says so, and the reproduction insists
    assert uvservo.load_config(CONFIGS / "trifocal_d.toml").scenario.pivot == "target"
    assert all("scenario.pivot='target'" in e.overrides for e in EXPERIMENTS if e.stem == "trifocal_d")
    betas = {e.key: uvservo.load_config(CONFIGS / f"{e.stem}.toml", list(e.overrides)).control.beta for e in EXPERIMENTS}
    assert betas == {"B": 0.5, "C": 0.5, "D": 0.5, "D_beta0.1": 0.1, "D_beta0.9": 0.9, "D_beta0.9_fast": 0.9,
                     "E": 0.5, "F": 0.05, "F_beta0": 0.0, "F_beta1": 1.0}
    paper = {e.key: e.paper for e in EXPERIMENTS}
    assert paper["F_beta1"] == "fails" and paper["D_beta0.9_fast"] == ""
    assert all(v == "converges" for k, v in paper.items() if k not in ("F_beta1", "D_beta0.9_fast"))
    for robot in ROBOTS:  # every override is a valid key
        for e in experiments():
            uvservo.Pipeline.from_config(uvservo.load_config(CONFIGS / f"{e.stem}.toml", [*ROBOTS[robot], *e.overrides]))


def test_reproduce_a_subset_writes_figures_table_and_resumes(tmp_path):
    out = tmp_path / "results"
    log = io.StringIO()
    rows = reproduce(out, "kinematic", only=["B", "F_beta1", "nu_broyden", "nu_rls"], stream=log)
    assert [r.key for r in rows] == ["B", "F_beta1", "nu_broyden", "nu_rls"]
    by_key = {r.key: r for r in rows}
    assert by_key["B"].status == "converged" and by_key["B"].as_in_paper == "yes"
    assert by_key["F_beta1"].status != "converged" and by_key["F_beta1"].as_in_paper == "yes"
    assert by_key["nu_broyden"].final_nu >= 0 and by_key["nu_broyden"].as_in_paper == ""
    assert "[ 4/4]" in log.getvalue()
    figures = {p.name for p in (out / "figures").iterdir()}
    assert {"fig3_B.png", "fig3_B.svg", "fig8_F_beta1.png", "eq9_nu_estimators.png", "eq9_nu_estimators.svg"} <= figures
    table = _csv(out)
    assert table["B"]["converged"] == "True" and table["F_beta1"]["converged"] == "False"
    assert float(table["B"]["path_length_m"]) > 0.05 and float(table["B"]["wall_time_s"]) > 0
    md = (out / "summary.md").read_text()
    assert "| B: translation" in md and "2 of 2 runs end as the paper reports" in md
    # finished experiments are not run again
    mtime = (out / "runs" / "B" / "record.npz").stat().st_mtime_ns
    log = io.StringIO()
    again = reproduce(out, "kinematic", only=["B", "F_beta1", "nu_broyden", "nu_rls"], figures=False, stream=log)
    assert "done before" in log.getvalue() and "running" not in log.getvalue()
    assert (out / "runs" / "B" / "record.npz").stat().st_mtime_ns == mtime
    assert [r.iterations for r in again] == [r.iterations for r in rows]
    # a different robot is a different run
    summary = json.loads((out / "runs" / "B" / "summary.json").read_text())
    assert summary["reproduce"]["robot"] == "kinematic"


def test_reproduce_cli_rejects_an_unknown_experiment(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--only", "G"]) == 2
    assert "unknown experiment(s) G" in capsys.readouterr().err


def test_full_kinematic_reproduction_matches_the_paper(tmp_path, capsys):
    out = tmp_path / "results"
    code = main(["reproduce", "--out", str(out), "--robot", "kinematic", "--workers", "2"])
    text = capsys.readouterr().out
    assert code == 0, text
    pngs = list((out / "figures").glob("*.png"))
    assert len(pngs) >= 6
    assert {"fig2_tensor_elements.png", "fig6_beta_comparison.png", "eq9_nu_estimators.png"} <= {p.name for p in pngs}
    table = _csv(out)
    for key in ("B", "C", "D", "D_beta0.1", "D_beta0.9", "E", "F", "F_beta0"):
        assert table[key]["status"] == "converged", (key, table[key]["reason"])
        assert table[key]["points_stayed_in_view"] == "True"
    assert table["F_beta1"]["status"] != "converged"
