"""``uvservo run --out``: one run's files, all swapped in together, never mixed with another's, never through a link."""

from __future__ import annotations

import json
import os
import resource
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from uvservo.cli import EXIT_CODES, EXIT_OUTPUT_ERROR, main
from uvservo.output import EXIT_OUTPUT_ERROR as OUTPUT_CODE

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples" / "configs"
QUICK = ["--set", "run.progress=false", "--set", "run.max_iterations=6"]


def _config(tmp_path: Path) -> Path:
    text = (EXAMPLES / "ibvs_translation_b.toml").read_text().replace('name = "puma560"', 'name = "free-camera"')
    path = tmp_path / "config.toml"
    path.write_text(text)
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_the_exit_code_of_an_output_error_is_the_writer_s():
    assert EXIT_OUTPUT_ERROR == OUTPUT_CODE == 4 and EXIT_CODES == (0, 1, 2, 3, 4)


def test_files_and_images_are_written_with_the_umask_not_0600(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", str(_config(tmp_path)), "--out", str(out), "--save-images", "2", *QUICK]) in (0, 1)
    files = [out / "summary.json", out / "record.npz", *sorted((out / "images").glob("*.png"))]
    assert len(files) > 3
    for path in files:
        assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~_umask(), path
    assert stat.S_IMODE(out.stat().st_mode) == 0o777 & ~_umask()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging directory left


def test_a_reused_out_is_refused_before_anything_runs_and_replaced_whole_with_overwrite(tmp_path, capsys):
    config = _config(tmp_path)
    out = tmp_path / "run"
    assert main(["run", str(config), "--out", str(out), "--save-images", "1", *QUICK]) in (0, 1)
    first = json.loads((out / "summary.json").read_text())
    (out / "log.txt").write_text("an earlier run's log\n")
    capsys.readouterr()
    # refused: exit 2, the message names the files and --overwrite, nothing changed
    assert main(["run", str(config), "--out", str(out), "--set", "run.max_iterations=2", *QUICK]) == 2
    err = capsys.readouterr().err
    assert "holds files of an earlier run" in err and "--overwrite" in err and "log.txt" in err
    assert json.loads((out / "summary.json").read_text()) == first
    # replaced as a whole: the earlier log and images are gone, not mixed with the new run's files
    assert main(["run", str(config), "--out", str(out), "--overwrite", *QUICK, "--set", "run.max_iterations=2"]) == 1
    assert sorted(p.name for p in out.iterdir()) == ["record.npz", "summary.json"]
    assert json.loads((out / "summary.json").read_text())["iterations"] == 2
    with np.load(out / "record.npz") as data:
        assert len(data["q"]) == 3
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_overwrite_needs_out(tmp_path, capsys):
    assert main(["run", str(_config(tmp_path)), "--overwrite", *QUICK]) == 2
    assert "--out" in capsys.readouterr().err


def test_links_inside_out_are_never_written_through(tmp_path, capsys):
    outside = tmp_path / "outside"
    outside.mkdir()
    victim_log, victim_png = outside / "log.txt", outside / "step.png"
    victim_log.write_text("keep me\n")
    victim_png.write_text("keep me too\n")
    out = tmp_path / "run"
    (out / "images").mkdir(parents=True)
    (out / "log.txt").symlink_to(victim_log)
    (out / "images" / "step_00000.png").symlink_to(victim_png)
    (out / "summary.json").symlink_to(outside / "summary.json")
    code = main(["run", str(_config(tmp_path)), "--out", str(out), "--overwrite", "--save-images", "1", *QUICK])
    assert code in (0, 1)
    assert victim_log.read_text() == "keep me\n" and victim_png.read_text() == "keep me too\n"
    assert not (outside / "summary.json").exists()
    for path in (out / "summary.json", out / "images" / "step_00000.png"):
        assert path.is_file() and not path.is_symlink(), path
    assert not (out / "log.txt").exists()  # the earlier directory, link and all, was replaced


def test_out_that_is_a_link_is_refused(tmp_path, capsys):
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "link").symlink_to(real)
    assert main(["run", str(_config(tmp_path)), "--out", str(tmp_path / "link"), *QUICK]) == 2
    assert "symbolic link" in capsys.readouterr().err
    assert list(real.iterdir()) == []


def _limited_run(out: Path, config: Path, limit_bytes: int, *extra: str) -> subprocess.CompletedProcess:
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    cmd = [sys.executable, "-m", "uvservo.cli", "run", str(config), "--out", str(out),
           "--set", "run.progress=false", *extra]
    return subprocess.run(cmd, capture_output=True, text=True, preexec_fn=limit, timeout=120,
                          env=dict(os.environ, PYTHONDONTWRITEBYTECODE="1"))


def test_a_file_size_limit_names_what_was_not_written_keeps_the_rest_and_exits_4(tmp_path):
    config = _config(tmp_path)
    out = tmp_path / "run"
    # the summary (about 3 kB) fits under 8 kB, the record of 25 iterations (about 16 kB) does not
    proc = _limited_run(out, config, 8000)
    assert proc.returncode == EXIT_OUTPUT_ERROR, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    assert "record.npz" in proc.stderr and "file-size limit" in proc.stderr, proc.stderr
    assert "status          converged" in proc.stdout  # the run's result is still reported
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "converged"
    assert not (out / "record.npz").exists()
    assert not [p for p in tmp_path.rglob(".*") if p.name != ".hypothesis"]  # no temporary file or staging left


def test_a_full_disk_while_saving_images_ends_the_images_not_the_run(tmp_path):
    config = _config(tmp_path)
    out = tmp_path / "run"
    # every PNG of the 1000 x 1000 view is over 31 kB; summary (3 kB) and record (22 kB) are not
    proc = _limited_run(out, config, 27_000, "--save-images", "1")
    assert proc.returncode == EXIT_OUTPUT_ERROR, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    assert "images/step_" in proc.stderr and "not attempted" in proc.stderr, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "converged"  # the run was not cut short by the images
    assert (out / "record.npz").is_file()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_an_unwritable_parent_is_refused_with_exit_2(tmp_path, capsys):
    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o555)
    try:
        assert main(["run", str(_config(tmp_path)), "--out", str(parent / "run"), *QUICK]) == 2
        assert "not writable" in capsys.readouterr().err
    finally:
        parent.chmod(0o755)


def test_overwrite_replaces_only_an_earlier_run_s_directory(tmp_path, capsys):
    project = tmp_path / "project"
    project.mkdir()
    (project / "notes.txt").write_text("not a run's file\n")
    (project / "summary.json").write_text("{}")
    assert main(["run", str(_config(tmp_path)), "--out", str(project), "--overwrite", *QUICK]) == 2
    err = capsys.readouterr().err
    assert "replaces only an earlier run's directory" in err and "notes.txt" in err, err
    assert (project / "notes.txt").read_text() == "not a run's file\n"
