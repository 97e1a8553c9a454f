"""uvservo.output: all-or-nothing directories, no write through a link, write failures collected."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from uvservo.errors import ConfigError, OutputError
from uvservo.output import OutputDir, clean_stale, write_file


def test_a_directory_appears_whole_and_replaces_the_old_one_whole(tmp_path):
    target = tmp_path / "run"
    with OutputDir(target) as out:
        out.write("summary.json", "{}")
        out.write("images/step_0.png", b"png")
        assert not target.exists(), "nothing is visible before the commit"
        out.commit()
    assert sorted(p.name for p in target.iterdir()) == ["images", "summary.json"]
    with OutputDir(target, overwrite=True) as out:
        out.write("record.npz", b"npz")
        out.commit()
    assert [p.name for p in target.iterdir()] == ["record.npz"], "the earlier run's files must not stay beside the new ones"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"], "no staging directory is left"


def test_a_directory_that_holds_files_is_refused_without_overwrite(tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "log.txt").write_text("earlier")
    with pytest.raises(ConfigError, match="holds files of an earlier run.*log.txt.*--overwrite"):
        OutputDir(tmp_path / "run")


def test_overwrite_refuses_a_directory_that_is_not_a_results_directory(tmp_path, monkeypatch):
    (tmp_path / ".git").mkdir()
    with pytest.raises(ConfigError, match="not a results directory"):
        OutputDir(tmp_path, overwrite=True)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    with pytest.raises(ConfigError, match="not a results directory"):
        OutputDir(work, overwrite=True)


def test_leaving_by_an_exception_keeps_the_old_contents(tmp_path):
    target = tmp_path / "run"
    target.mkdir()
    (target / "summary.json").write_text("old")
    with pytest.raises(RuntimeError):
        with OutputDir(target, overwrite=True) as out:
            out.write("summary.json", "new")
            raise RuntimeError("the run failed")
    assert (target / "summary.json").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_no_write_goes_through_a_link(tmp_path):
    outside = tmp_path / "outside.txt"
    outside.write_text("keep")
    root = tmp_path / "sweep"
    root.mkdir()
    (root / "trials").symlink_to(tmp_path)
    (root / "trials.csv").symlink_to(outside)
    with pytest.raises(OutputError, match="symbolic link"):
        write_file(root, "trials/t0.json", "{}")
    with pytest.raises(OutputError, match="symbolic link"):
        write_file(root, "trials.csv", "x")
    assert outside.read_text() == "keep" and not (tmp_path / "t0.json").exists()
    with pytest.raises(ValueError, match="relative path inside"):
        write_file(root, "../escape.txt", "x")


def test_new_files_take_the_umask_not_0600(tmp_path):
    path = write_file(tmp_path, "summary.json", "{}")
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask


def test_a_file_size_limit_keeps_what_could_be_written_and_names_what_could_not(tmp_path):
    script = textwrap.dedent(f"""
        import resource
        from uvservo.errors import OutputError
        from uvservo.output import OutputDir
        resource.setrlimit(resource.RLIMIT_FSIZE, (1000, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
        with OutputDir({str(tmp_path / 'run')!r}) as out:
            out.write("summary.json", "{{}}")
            out.write("record.npz", b"x" * 5000)
            try:
                out.commit()
            except OutputError as err:
                print("ERROR", err)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert "ERROR could not write record.npz (the file-size limit was reached)" in done.stdout, done.stderr
    assert "written: summary.json" in done.stdout
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["summary.json"]


def test_stale_staging_of_a_dead_process_is_cleaned_and_a_live_ones_kept(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    pid = int(dead.stdout)
    (tmp_path / f".run.partial-{pid}-abc123").mkdir()
    (tmp_path / f".trials.csv.{pid}.tmp").write_text("x")
    live = tmp_path / f".run.partial-{os.getppid()}-def456"
    live.mkdir()
    removed = clean_stale(tmp_path)
    assert sorted(p.name for p in removed) == sorted([f".run.partial-{pid}-abc123", f".trials.csv.{pid}.tmp"])
    assert live.exists()
