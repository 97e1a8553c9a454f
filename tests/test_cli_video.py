"""`uvservo run --video` and `uvservo plot --video`: a file cv2.VideoCapture reads back, one frame per observed step."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest

from uvservo.cli import main

CONFIG = Path(__file__).resolve().parents[1] / "examples" / "configs" / "trifocal_b.toml"


def _frames(path: Path) -> int:
    capture = cv2.VideoCapture(str(path))
    assert capture.isOpened(), f"{path} does not open"
    n = 0
    while capture.read()[0]:
        n += 1
    capture.release()
    return n


def test_run_video_has_one_frame_per_observed_step(tmp_path):
    out, video = tmp_path / "run", tmp_path / "run.mp4"
    code = main(["run", str(CONFIG), "--out", str(out), "--video", str(video), "--set", "run.progress=false"])
    summary = json.loads((out / "summary.json").read_text())
    assert code == 0 and summary["status"] == "converged"
    assert _frames(video) == summary["iterations"] + 1  # the start and each iteration
    assert not list(tmp_path.glob(".*tmp*")), "a temporary video file was left behind"

    again = tmp_path / "again.avi"
    assert main(["plot", str(out), "--out", str(tmp_path / "figures"), "--video", str(again)]) == 0
    assert _frames(again) == summary["iterations"] + 1


@pytest.mark.parametrize("suffix", [".mkv", ".gif"])
def test_run_video_refuses_a_suffix_it_cannot_write(tmp_path, capsys, suffix):
    code = main(["run", str(CONFIG), "--video", str(tmp_path / f"v{suffix}"), "--set", "run.progress=false"])
    assert code == 2
    err = capsys.readouterr().err
    assert ".mp4" in err and ".avi" in err and suffix in err
