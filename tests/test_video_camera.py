"""The video camera replaying a recorded sequence of a moving tag target, through the apriltag extractor."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from uvservo.errors import ConfigError
from uvservo.math.projection import intrinsic_matrix, project_points
from uvservo.math.transforms import euler_xyz_deg, invert_transform, make_transform
from uvservo.record import ServoRecord
from uvservo.registry import Registry
from uvservo.servo import guarded
from uvservo.testing import check_component
from uvservo_plugins.tags import render_target, tag_board
from uvservo_plugins.cameras.video import CameraError, EndOfVideoError, VideoCamera
from uvservo_plugins.feature_extractors.apriltag import AprilTagFeatureExtractor

SIZE = (640, 480)
FPS = 12.5
FRAMES = 10
K = intrinsic_matrix(600.0, 320.0, 240.0)
BOARD = tag_board(2, 3, tag_size_m=0.035)


def target_pose(t: float) -> np.ndarray:
    """The board's pose at ``t`` in [0, 1]: it slides, turns and tilts in front of a camera at the origin."""
    w, h = BOARD.faces[0].size_m
    centre = np.array([-0.05 + 0.1 * t, 0.03 * np.sin(3 * t), 0.45 + 0.1 * t])
    T_centre_board = make_transform(None, np.array([-w / 2, -h / 2, 0.0]))
    return make_transform(euler_xyz_deg([20 * t - 10, 15 - 30 * t, 40 * t]), centre) @ T_centre_board


def write_video(path, frames: int = FRAMES, fps: float = FPS, seed: int = 0) -> list[np.ndarray]:
    """Render the moving board to an MJPG .avi at ``path``; the true corners ``(N, 2)`` of each frame."""
    rng = np.random.default_rng(seed)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, SIZE, isColor=False)
    assert writer.isOpened(), "this OpenCV cannot write MJPG .avi files"
    truth = []
    for k in range(frames):
        T = target_pose(k / max(frames - 1, 1))
        image = render_target(BOARD, K, np.eye(4), SIZE, T_world_target=T, supersampling=3).astype(float)
        image = np.clip(np.rint(image + rng.normal(0.0, 1.0, image.shape)), 0, 255).astype(np.uint8)
        writer.write(image)
        truth.append(project_points(K, invert_transform(T), BOARD.points))
    writer.release()
    return truth


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("video") / "tags.avi"
    return path, write_video(path)


def test_replay_gives_each_frames_corners_and_timestamps(recording):
    path, truth = recording
    camera = VideoCamera(source=str(path))
    extractor = AprilTagFeatureExtractor(tag_ids=tuple(BOARD.tag_ids))
    assert camera.image_size == SIZE
    stamps, worst = [], []
    for k in range(FRAMES):
        obs = camera.capture()
        assert obs.image.shape == (SIZE[1], SIZE[0]) and obs.image.dtype == np.uint8
        out = extractor.extract(obs)
        assert np.array_equal(out.ids, BOARD.ids)
        assert not out.missing.any(), f"frame {k}: tags {sorted(set(out.ids[out.missing] // 4))} not found"
        worst.append(np.linalg.norm(out.xy - truth[k], axis=1).max())
        stamps.append(obs.timestamp_s)
    camera.close()
    # MJPG compresses (measured: 0.04 px RMS, 0.12 px at worst)
    assert max(worst) < 0.5, f"corner errors per frame {np.round(worst, 3)}"
    assert stamps[0] == pytest.approx(0.0, abs=1e-9)
    assert np.allclose(np.diff(stamps), 1.0 / FPS, atol=1e-6)
    # the board moves: the frames are not one repeated
    assert np.linalg.norm(truth[-1] - truth[0], axis=1).min() > 20


def test_the_loops_sensing_reads_the_replay_in_a_fixed_point_order(recording):
    from uvservo.servo.sensing import Sensing

    path, truth = recording
    camera = VideoCamera(source=str(path))
    sensing = Sensing(camera, AprilTagFeatureExtractor(tag_ids=tuple(BOARD.tag_ids)))
    sensing.reset()
    for k in range(3):
        points = sensing.points()
        assert points.shape == (len(BOARD.ids), 2) and np.abs(points - truth[k]).max() < 0.5
    assert np.array_equal(sensing.ids, BOARD.ids)
    camera.close()


def test_the_end_of_a_file_is_an_error_naming_it(recording):
    path, _ = recording
    camera = VideoCamera(source=str(path))
    for _ in range(FRAMES):
        camera.capture()
    with pytest.raises(EndOfVideoError, match=rf"'{path}' ended after {FRAMES} frames captured \(loop = false\)"):
        camera.capture()
    camera.close()


def test_the_servo_loop_stops_at_the_end_of_a_file(recording):
    path, _ = recording

    class StandStill:
        stopped = 0

        def stop(self):
            self.stopped += 1

    camera, robot, record = VideoCamera(source=str(path)), StandStill(), ServoRecord()
    ok, _ = guarded(record, robot, lambda: [camera.capture() for _ in range(FRAMES + 1)], "teaching")
    camera.close()
    assert not ok and robot.stopped == 1
    assert record.status == "component_error" and "EndOfVideoError" in record.reason and str(path) in record.reason


def test_loop_starts_again_and_its_timestamps_keep_increasing(recording):
    path, _ = recording
    camera = VideoCamera(source=str(path), loop=True)
    first = [camera.capture() for _ in range(FRAMES)]
    again = [camera.capture() for _ in range(3)]
    camera.close()
    for a, b in zip(first, again):
        assert np.array_equal(a.image, b.image)
    stamps = [o.timestamp_s for o in first + again]
    assert np.allclose(np.diff(stamps), 1.0 / FPS, atol=1e-6)


def test_flush_frames_drops_frames_before_each_capture(recording):
    path, _ = recording
    plain = VideoCamera(source=str(path))
    frames = [plain.capture().image for _ in range(FRAMES)]
    plain.close()
    flushing = VideoCamera(source=str(path), flush_frames=2)
    for k in range(3):
        obs = flushing.capture()
        assert np.array_equal(obs.image, frames[3 * k + 2])
        assert obs.timestamp_s == pytest.approx((3 * k + 2) / FPS, abs=1e-6)
    flushing.close()


def test_an_image_sequence_plays_as_a_file(tmp_path):
    for k in range(3):
        cv2.imwrite(str(tmp_path / f"frame_{k:03d}.png"), np.full((30, 40), 60 * k + 10, np.uint8))
    camera = VideoCamera(source=str(tmp_path / "frame_%03d.png"), loop=True)
    observations = [camera.capture() for _ in range(5)]
    camera.close()
    assert camera.image_size == (40, 30)
    assert [int(o.image.mean()) for o in observations] == [10, 70, 130, 10, 70]
    assert np.all(np.diff([o.timestamp_s for o in observations]) > 0)


def test_colour_frames_are_rgb(recording):
    path, _ = recording
    grey = VideoCamera(source=str(path))
    colour = VideoCamera(source=str(path), color=True)
    g, c = grey.capture().image, colour.capture().image
    grey.close()
    colour.close()
    assert c.shape == (SIZE[1], SIZE[0], 3)
    assert np.abs(cv2.cvtColor(c, cv2.COLOR_RGB2GRAY).astype(int) - g).max() <= 1


def test_close_releases_the_file_and_is_safe_to_repeat(recording):
    path, _ = recording
    camera = VideoCamera(source=path)  # a path object is a file's path too
    assert camera.config.source == str(path)
    camera.capture()
    camera.close()
    camera.close()
    with pytest.raises(CameraError, match="is closed"):
        camera.capture()


# ----------------------------------------------------------------- opening


def test_a_missing_file_is_an_error_naming_it(tmp_path):
    missing = tmp_path / "no_such_video.avi"
    with pytest.raises(CameraError, match=rf"cannot open file '{missing}': there is no such file"):
        VideoCamera(source=str(missing))


def test_a_file_that_is_no_video_is_an_error_naming_it(tmp_path):
    junk = tmp_path / "notes.avi"
    junk.write_text("not a video")
    with pytest.raises(CameraError, match=rf"cannot open file '{junk}' \(backend any\): it is not a video"):
        VideoCamera(source=str(junk))


def test_a_device_that_is_not_there_is_an_error_naming_it():
    with pytest.raises(CameraError, match="cannot open device 97 "):
        VideoCamera(source=97)
    with pytest.raises(CameraError, match="cannot open device 98 "):
        VideoCamera(source="98")  # digits are a device index


def test_a_file_cannot_be_asked_for_another_size_or_rate(recording):
    path, _ = recording
    with pytest.raises(CameraError, match=r"has frames of 640 x 480 px; image_width_px = 320 cannot be asked of a file"):
        VideoCamera(source=str(path), image_width_px=320)
    with pytest.raises(CameraError, match=r"plays at 12.5 fps; fps = 30 cannot be asked of a file"):
        VideoCamera(source=str(path), fps=30)
    VideoCamera(source=str(path), image_width_px=640, image_height_px=480, fps=FPS).close()


@pytest.mark.parametrize(
    "params, message",
    [
        ({"source": 0, "loop": True}, "loop = true replays a video file; the source 0 is a device"),
        ({"source": "rtsp://camera.local/stream", "loop": True}, "is a stream"),
        ({"source": -1}, "a device index must be >= 0"),
        ({"source": " "}, "got an empty string"),
        ({"backend": "QT"}, "backend must be one of any, V4L2"),
        ({"flush_frames": -1}, "flush_frames"),
    ],
)
def test_bad_configs_are_refused(params, message):
    with pytest.raises(ConfigError, match=message):
        VideoCamera(**params)


# ----------------------------------------------------------------- the test pattern and the kit


def test_the_default_is_a_still_test_pattern_with_its_own_clock():
    camera = VideoCamera()
    a, b = camera.capture(), camera.capture()
    assert camera.image_size == (640, 480) and a.image.shape == (480, 640)
    assert np.array_equal(a.image, b.image) and b.timestamp_s - a.timestamp_s == pytest.approx(1 / 30)
    assert len(AprilTagFeatureExtractor().extract(a).ids) == 0
    sized = VideoCamera(image_width_px=320, image_height_px=200, fps=10, color=True)
    obs = sized.capture()
    assert sized.image_size == (320, 200) and obs.image.shape == (200, 320, 3)
    assert sized.capture().timestamp_s == pytest.approx(0.1)


def test_conformance(recording):
    path, _ = recording
    check_component("cameras", VideoCamera)
    check_component("cameras", (VideoCamera, {"source": str(path), "loop": True}))


def test_video_and_apriltag_by_name_through_the_registry(recording):
    path, truth = recording
    registry = Registry(entry_points=lambda group: [])
    registry.register("cameras", "video", VideoCamera)
    registry.register("feature_extractors", "apriltag", AprilTagFeatureExtractor)
    camera = registry.make("cameras", "video", source=str(path))
    extractor = registry.make("feature_extractors", "apriltag")
    out = extractor.extract(camera.capture())
    camera.close()
    assert np.array_equal(out.ids, BOARD.ids) and np.abs(out.xy - truth[0]).max() < 1.0
