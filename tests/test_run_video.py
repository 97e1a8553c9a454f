"""The run video: one frame per observed step, of the image size, showing the points; made live or from a record."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from uvservo.config import load_config
from uvservo.errors import OutputError
from uvservo.images import ImageSaver
from uvservo.pipeline import Pipeline
from uvservo.video import CODECS, VideoWriter, video_from_record

CONFIG = Path(__file__).resolve().parents[1] / "examples" / "configs" / "trifocal_b.toml"
STEPS = 10  # iterations of the short run: STEPS + 1 observed steps


def _frames(path: Path) -> tuple[float, list[np.ndarray]]:
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened(), f"cv2.VideoCapture cannot open {path}"
    count = cap.get(cv2.CAP_PROP_FRAME_COUNT)
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    return count, frames


def _run(tmp: Path, suffix: str, seed: int = 0, save_every: int | None = None):
    config = load_config(CONFIG, [f"run.max_iterations={STEPS}", f"run.seed={seed}"])
    video = VideoWriter(tmp / f"run{suffix}", fps=10)
    observers = [video]
    saver = None
    if save_every is not None:
        saver = ImageSaver(tmp / "images", save_every)
        observers.append(saver)
    record = Pipeline.from_config(config).run(config.scenario, observers=observers)
    if saver is not None:
        saver.finish()
    return record, video, video.finish()


def _shows_points(frame: np.ndarray, points: np.ndarray) -> None:
    """Pixels near every visible point differ from the background, which is black far from them all."""
    grey = frame.max(axis=2).astype(int)
    for u, v in points:
        if not (np.isfinite(u) and np.isfinite(v)):
            continue
        x, y = int(u), int(v)
        patch = grey[max(0, y - 20) : y + 21, max(0, x - 20) : x + 21]
        assert patch.max() > 100, f"nothing drawn near the point at ({u:.1f}, {v:.1f}) px"
    assert grey[10:60, 10:60].max() < 30, "the background far from the points is not black"


@pytest.mark.parametrize("suffix", sorted(CODECS))
def test_live_video_has_one_frame_per_step_of_the_image_size_showing_the_points(tmp_path, suffix):
    record, video, path = _run(tmp_path, suffix, seed=3)
    steps = len(record.points)
    assert steps == record.iterations + 1 == STEPS + 1
    assert path == tmp_path / f"run{suffix}" and video.frames == steps
    count, frames = _frames(path)
    assert count == steps and len(frames) == steps
    assert all(f.shape == (1000, 1000, 3) for f in frames)
    for k in (0, steps // 2, steps - 1):
        _shows_points(frames[k], record.points[k])
    # the points move: the first and last frames differ where the points are
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).max() > 100
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary file left


def test_video_from_record_uses_the_saved_images_where_they_exist(tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    record, _, _ = _run(run_dir, ".mp4", save_every=4)
    record.save(run_dir)
    saved = sorted(int(p.stem.split("_")[1]) for p in (run_dir / "images").glob("step_*.png"))
    assert saved == [0, 4, 8, STEPS]
    path = video_from_record(run_dir, tmp_path / "again.avi")
    count, frames = _frames(path)
    assert count == len(frames) == len(record.points)
    assert frames[0].shape == (1000, 1000, 3)
    for k in range(len(frames)):
        if k not in saved:
            _shows_points(frames[k], record.points[k])
        # the saver draws its caption at the top left; a point-only frame has none there
        caption = frames[k][5:60, 5:200].max()
        assert (caption > 100) == (k in saved), f"step {k}: background {'not ' if k in saved else ''}from the saved image"


def test_the_same_frames_live_and_from_the_record(tmp_path):
    record, _, live = _run(tmp_path, ".avi", seed=1)
    record.save(tmp_path / "rec")
    _, a = _frames(live)
    _, b = _frames(video_from_record(tmp_path / "rec", tmp_path / "rec.avi"))
    assert len(a) == len(b)
    # Motion JPEG of the same frames decodes to the same pixels
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_a_suffix_that_cannot_be_written_is_refused_naming_those_that_can(tmp_path):
    with pytest.raises(ValueError, match=r"\.mp4 \(mp4v\), \.avi \(MJPG\); got .*run\.mkv"):
        VideoWriter(tmp_path / "run.mkv")
    with pytest.raises(OutputError, match="does not exist"):
        VideoWriter(tmp_path / "missing" / "run.mp4")


def test_a_run_without_steps_writes_nothing(tmp_path):
    video = VideoWriter(tmp_path / "run.mp4")
    with pytest.raises(OutputError, match="no frame"):
        video.finish()
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(FileNotFoundError, match="record.npz"):
        video_from_record(tmp_path, tmp_path / "v.mp4")
