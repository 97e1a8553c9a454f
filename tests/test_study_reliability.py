"""The studies under faults: resume keyed on the config, reused output directories, dying workers, damaged trial
files, signals during the final writes, exit codes, and the new users' items (issues 17 and 18)."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from uvservo.errors import ConfigError, OutputError, RegistryError
from uvservo.study.commands import add_commands

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "examples" / "configs"
SMALL = ROOT / "examples" / "sweeps" / "small.toml"


def study_main(argv: list[str]) -> int:
    """What the CLI's main does with the study commands: exit codes 2 and 4 for the errors the handlers raise."""
    parser = argparse.ArgumentParser(prog="uvservo")
    add_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, RegistryError) as err:
        print(f"uvservo: error: {err}", file=sys.stderr)
        return 2
    except OutputError as err:
        print(f"uvservo: error: {err}", file=sys.stderr)
        return 4


def _small_sweep(tmp_path, count=2, extra=""):
    text = SMALL.read_text().replace("count = 2", f"count = {count}")
    base = (SMALL.parent / "../configs/reference_kinematic.toml").resolve().as_posix()
    import re

    text = re.sub(r'^base = .*$', f'base = "{base}"', text, flags=re.M)
    path = tmp_path / "sweep.toml"
    path.write_text(text + extra)
    return path


# ------------------------------------------------------------ reproduce: resume on the whole config (#2)
def test_reproduce_resumes_only_a_run_of_the_same_resolved_config(tmp_path, capsys):
    from uvservo.study.reproduce import reproduce

    configs = tmp_path / "configs"
    shutil.copytree(CONFIGS, configs)
    out = tmp_path / "out"
    import io

    first = reproduce(out, only=["B"], figures=False, configs=configs, stream=io.StringIO())
    summary = json.loads((out / "runs" / "B" / "summary.json").read_text())
    assert len(summary["reproduce"]["config_hash"]) == 20 and summary["uvservo_version"]
    log = io.StringIO()
    reproduce(out, only=["B"], figures=False, configs=configs, stream=log)
    assert "done before" in log.getvalue()
    # the same robot and overrides, another config: run again, not a false success
    path = configs / "trifocal_b.toml"
    path.write_text(path.read_text().replace("max_iterations = 400", "max_iterations = 5"))
    log = io.StringIO()
    again = reproduce(out, only=["B"], figures=False, configs=configs, stream=log)
    assert "done before" not in log.getvalue()
    assert first[0].status == "converged" and again[0].status == "max_iterations" and again[0].iterations == 5


def test_reproduce_refuses_a_directory_of_other_files_and_workers_0(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "log.txt").write_text("an earlier run")
    assert study_main(["reproduce", "--out", str(out), "--only", "B", "--no-nu"]) == 2
    assert "log.txt" in capsys.readouterr().err and (out / "log.txt").is_file()
    assert study_main(["reproduce", "--out", str(tmp_path / "w"), "--workers", "0"]) == 2
    assert "--workers takes a number of processes >= 1; got 0" in capsys.readouterr().err
    # --overwrite replaces the directory whole
    assert study_main(["reproduce", "--out", str(out), "--only", "B", "--no-nu", "--overwrite"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["figures", "runs", "summary.csv", "summary.md"]
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no staging left


def test_reproduction_table_escapes_its_pipes_and_fig2_has_no_27_entry_legend(tmp_path):
    import io

    from uvservo.plotting import RunData
    from uvservo.study.figures import tensor_elements_figure
    from uvservo.study.reproduce import doc_table, reproduce

    rows = reproduce(tmp_path / "out", only=["D"], nu=False, figures=False, stream=io.StringIO())
    assert "feature error \\|s - s*\\|" in doc_table(rows).splitlines()[0]
    assert doc_table(rows).splitlines()[0].count(" | ") == len(doc_table(rows).splitlines()[2].split(" | ")) - 1
    fig = tensor_elements_figure(RunData.load(tmp_path / "out" / "runs" / "D", "D"))
    elements = fig.axes[1]
    assert elements.get_legend() is None and len(fig.axes) == 3  # the colour bar names the elements
    assert len(fig.axes[2].get_yticklabels()) == 27


# ------------------------------------------------------------ compare: a reused --out (#4), small items (#17, new users)
def test_compare_refuses_a_used_out_and_replaces_it_whole_with_overwrite(tmp_path, capsys):
    out = tmp_path / "cmp"
    (out / "variants" / "09_old").mkdir(parents=True)
    (out / "log.txt").write_text("old")
    argv = ["compare", str(CONFIGS / "trifocal_b.toml"), "--vary", "control.beta=0.5", "--out", str(out), "--no-figures",
            "--set", "run.max_iterations=3"]
    assert study_main(argv) == 2
    assert "holds files of an earlier run" in capsys.readouterr().err and (out / "log.txt").exists()
    assert study_main([*argv, "--overwrite"]) == 0
    text = capsys.readouterr().out
    assert "figures in" not in text  # --no-figures
    assert sorted(p.name for p in out.iterdir()) == ["summary.csv", "summary.md", "variants"]
    assert [p.name for p in (out / "variants").iterdir()] == ["01_control.beta-0.5"]


def test_compare_names_the_key_of_an_empty_vary_and_writes_the_scenario_that_ran(tmp_path, capsys):
    assert study_main(["compare", str(CONFIGS / "trifocal_b.toml"), "--vary", "control.beta=", "--out", str(tmp_path / "a")]) == 2
    assert "--vary control.beta: no values" in capsys.readouterr().err
    out = tmp_path / "b"
    code = study_main(["compare", str(CONFIGS / "trifocal_b.toml"), "--vary", "control.beta=0.5", "--out", str(out),
                       "--set", "scenario.translation_m=[0.01,0,0]", "--set", "run.max_iterations=3", "--no-figures"])
    assert code == 0, capsys.readouterr()
    md = (out / "summary.md").read_text()
    assert "translation [0.01, 0, 0] m" in md and "[0.054" not in md


def test_image_path_titles_keep_long_variant_names_whole():
    import numpy as np

    from uvservo.plotting import RunData
    from uvservo.study.figures import image_paths_figure

    label = "pipeline=a_very_long_pipeline_file_name, estimator.name=least-squares, control.beta=0.05"
    run = RunData({"points": np.zeros((2, 6, 2)), "points_desired": np.ones((6, 2))}, {"status": "converged"}, label)
    title = image_paths_figure([run]).axes[0].get_title()
    assert " ".join(title.split()) == label and "\n" in title


# ------------------------------------------------------------ sweep: damaged trial files (#9), exit codes (#14)
def test_a_sweep_resumed_over_damaged_trial_files_runs_them_again(tmp_path, capsys):
    from uvservo.study.plan import load_sweep
    from uvservo.study.sweep import run_sweep

    import io

    sweep = load_sweep(_small_sweep(tmp_path))
    out = tmp_path / "out"
    run_sweep(sweep, out, figures=False, stream=io.StringIO())
    trials = sorted(p.name for p in (out / "trials").iterdir())
    good = json.loads((out / "trials" / trials[1] / "summary.json").read_text())
    (out / "trials" / trials[0] / "summary.json").write_text("[1, 2]")
    (out / "trials" / trials[1] / "summary.json").write_text(json.dumps({k: v for k, v in good.items() if k != "status"}))
    third = json.loads((out / "trials" / trials[2] / "summary.json").read_text())
    (out / "trials" / trials[2] / "summary.json").write_text(json.dumps({**third, "iterations": "many"}))
    log = io.StringIO()
    outcome = run_sweep(sweep, out, figures=False, stream=log)
    assert outcome.done_before == 1 and outcome.ran == 3 and outcome.complete, log.getvalue()
    assert "has no finished run's 'status'" in log.getvalue() and "holds a JSON list" in log.getvalue()
    assert "whole numbers" in log.getvalue()


def test_a_sweep_whose_trials_all_end_component_error_does_not_exit_0(tmp_path, capsys, monkeypatch):
    import uvservo.study.core as core

    real = core.run

    def broken(*args, **kwargs):
        row = real(*args, **kwargs)
        row.status, row.converged, row.summary["status"] = "component_error", False, "component_error"
        return row

    monkeypatch.setattr(core, "run", broken)
    code = study_main(["sweep", str(_small_sweep(tmp_path)), "--out", str(tmp_path / "out"), "--no-figures"])
    err = capsys.readouterr().err
    assert code == 3 and "4 of 4 trials ended component_error" in err


def test_a_sweep_refuses_an_out_of_other_files(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert study_main(["sweep", str(_small_sweep(tmp_path)), "--out", str(out)]) == 2
    assert "notes.txt" in capsys.readouterr().err


# ------------------------------------------------------------ sweep: a signal during the final writes (#7)
def test_a_signal_while_the_sweep_writes_its_report_leaves_every_file_and_says_so(tmp_path, capsys, monkeypatch):
    import uvservo.study.sweep as sw

    real = sw.markdown_summary

    def signalled(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)
        return real(*args, **kwargs)

    monkeypatch.setattr(sw, "markdown_summary", signalled)
    out = tmp_path / "out"
    code = study_main(["sweep", str(_small_sweep(tmp_path)), "--out", str(out), "--no-figures"])
    err = capsys.readouterr().err
    assert code == 1, err
    assert "interrupted: 4 of 4 trials are finished and kept" in err and "nothing was written" not in err
    assert (out / "trials.csv").read_text().count("\n") == 5 and (out / "summary.md").is_file()


# ------------------------------------------------------------ sweep: a worker that dies, a main process killed (#6)
def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                out.append(int(d.name))
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_a_worker_that_dies_loses_its_trials_and_the_sweep_still_writes_its_report(tmp_path):
    import io

    from uvservo.study.plan import load_sweep
    from uvservo.study.report import read_trials_csv
    from uvservo.study.sweep import run_sweep

    sweep = load_sweep(_small_sweep(tmp_path, count=4))
    killed = []

    def kill_a_worker(row):
        if not killed:
            victims = _children(os.getpid())
            os.kill(victims[-1], signal.SIGKILL)
            killed.append(victims[-1])
            time.sleep(0.5)

    out = tmp_path / "out"
    outcome = run_sweep(sweep, out, workers=2, figures=False, stream=io.StringIO(), on_result=kill_a_worker)
    assert killed and outcome.lost and not outcome.complete
    rows = read_trials_csv(out / "trials.csv")
    lost = [r for r in rows if r["status"] == "worker_lost"]
    assert {r["trial"] for r in lost} == set(outcome.lost) and all(r["success"] == "false" for r in lost)
    assert len(rows) == 8 and "lost: " in (out / "summary.md").read_text()
    assert not any((out / "trials" / t).exists() for t in outcome.lost)  # not stored: a resume runs them
    again = run_sweep(sweep, out, workers=1, figures=False, stream=io.StringIO())
    assert again.complete and again.ran == len(outcome.lost)


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_workers_exit_when_the_sweep_process_is_killed(tmp_path):
    path = _small_sweep(tmp_path, count=40)
    script = (
        "import sys, argparse; from uvservo.study.commands import add_commands; p = argparse.ArgumentParser(); "
        "add_commands(p.add_subparsers(dest='c')); a = p.parse_args(sys.argv[1:]); sys.exit(a.func(a))"
    )
    proc = subprocess.Popen([sys.executable, "-c", script, "sweep", str(path), "--workers", "2", "--out", str(tmp_path / "o"),
                             "--no-figures"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 30
        while len(_children(proc.pid)) < 2 and time.time() < deadline:
            time.sleep(0.2)
        workers = _children(proc.pid)
        assert len(workers) >= 2
    finally:
        proc.kill()
        proc.wait()
    deadline = time.time() + 10
    while any(Path(f"/proc/{w}").exists() and "Z" not in (Path(f"/proc/{w}/stat").read_text().rsplit(")", 1)[1].split()[:1])
              for w in workers) and time.time() < deadline:
        time.sleep(0.2)
    alive = [w for w in workers if Path(f"/proc/{w}").exists()
             and (Path(f"/proc/{w}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z")]
    assert not alive, f"workers {alive} outlived the killed sweep"
