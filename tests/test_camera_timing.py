"""The simulated cameras' clock and timing faults (cameras._timing): timestamps, latency, drops, freezing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

import uvservo
from uvservo.errors import ConfigError
from uvservo.interfaces import Camera, Observation
from uvservo.sim import Scene, SimulatedCamera
from uvservo_plugins.cameras._timing import CameraTimingConfig, TimedCamera
from uvservo_plugins.cameras.pinhole import PinholeCamera

CONFIGS = Path(__file__).resolve().parents[1] / "examples" / "configs"


class CounterConfig(CameraTimingConfig):
    pass


class Counter(SimulatedCamera, Camera):
    """Renders frame ``r`` (the number of renders so far) as one point at ``(r, r)`` plus seeded noise."""

    Config = CounterConfig

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        self.renders = 0
        self.reseed(0)

    @property
    def image_size(self):
        return (100, 100)

    def reseed(self, seed=None):
        self._rng = np.random.default_rng(seed)

    def render(self, T_world_cam, scene):
        r = self.renders
        self.renders += 1
        return Observation(image_size=self.image_size, points=np.array([[r, r]], float) + self._rng.normal(0, 1e-3, (1, 2)),
                           ids=scene.ids)


class TimedCounter(TimedCamera, Counter):
    pass


class Mount:
    """A stand-in world: a still camera, and a pose counter that shows last_pose follows the present."""

    def __init__(self):
        self.scene = Scene(np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0], [0.0, 0.1, 1.0], [0.1, 0.1, 1.2]]))
        self.calls = 0

    def camera_pose(self):
        self.calls += 1
        T = np.eye(4)
        T[0, 3] = 1e-4 * self.calls  # a slow drift: each capture a new pose
        return T


def _camera(cls=TimedCounter, seed=0, **params):
    cam = cls(**params)
    cam.attach(Mount())
    cam.reseed(seed)
    return cam


def _frame(obs: Observation) -> int:
    """The render a Counter observation came from."""
    return int(round(obs.points[0, 0]))


def test_each_frame_is_stamped_by_the_simulated_clock():
    cam = _camera(fps=10.0)
    obs = [cam.capture() for _ in range(6)]
    assert [o.timestamp_s for o in obs] == [n / 10.0 for n in range(6)]
    assert [_frame(o) for o in obs] == list(range(6))
    cam.reseed(0)  # a new run: the clock starts again
    assert cam.capture().timestamp_s == 0.0 and cam.frame_index == 1
    default = _camera()
    assert [default.capture().timestamp_s for _ in range(3)] == [0.0, 1 / 30, 2 / 30]  # 30 Hz by default


@pytest.mark.parametrize("latency", [1, 2, 3])
def test_latency_returns_the_frame_taken_that_many_frames_earlier(latency):
    cam = _camera(latency_frames=latency, fps=30.0)
    obs = [cam.capture() for _ in range(10)]
    expected = [max(0, n - latency) for n in range(10)]
    assert [_frame(o) for o in obs] == expected  # the first frames repeat the first capture
    assert [o.timestamp_s for o in obs] == [e / 30.0 for e in expected]
    assert cam.renders == 10  # a frame is taken at every capture
    # the delayed frames are the very frames taken then, noise included
    plain = _camera(cls=Counter)
    taken = [plain.capture() for _ in range(10)]
    for o, e in zip(obs, expected):
        assert np.array_equal(o.points, taken[e].points)


def test_the_true_pose_is_the_present_one_whatever_frame_is_delivered():
    cam = _camera(latency_frames=2)
    for _ in range(5):
        cam.capture()
    assert cam.last_pose[0, 3] == pytest.approx(5e-4)  # the fifth pose, not the third


def test_dropped_frames_repeat_the_previous_observation_and_timestamp_seeded():
    cam = _camera(drop_fraction=0.3, seed=5)
    obs = [cam.capture() for _ in range(2000)]
    stamps = np.array([o.timestamp_s for o in obs])
    repeated = np.flatnonzero(np.diff(stamps) == 0) + 1
    assert 0.26 < len(repeated) / len(obs) < 0.34
    assert obs[0].timestamp_s == 0.0  # the first frame always arrives
    for n in repeated[:50]:
        assert obs[n] is obs[n - 1]
    fresh = np.setdiff1d(np.arange(len(obs)), repeated)
    assert all(_frame(obs[n]) == n and obs[n].timestamp_s == n / 30.0 for n in fresh[:200])
    again = _camera(drop_fraction=0.3, seed=5)
    assert [o.timestamp_s for o in (again.capture() for _ in range(2000))] == stamps.tolist()
    other = _camera(drop_fraction=0.3, seed=6)
    assert [o.timestamp_s for o in (other.capture() for _ in range(2000))] != stamps.tolist()


def test_drops_leave_the_noise_of_the_frames_that_arrive_as_it_was():
    dropping, plain = _camera(drop_fraction=0.5, seed=2), _camera(cls=Counter, seed=2)
    for _ in range(200):
        o, p = dropping.capture(), plain.capture()
        if dropping.delivered_frame == dropping.frame_index - 1:  # arrived now
            assert np.array_equal(o.points, p.points)


def test_no_drop_draws_without_drops():
    cam = _camera(seed=4)
    state = cam._drop_rng.bit_generator.state
    for _ in range(20):
        cam.capture()
    assert cam._drop_rng.bit_generator.state == state


@pytest.mark.parametrize("latency", [0, 2])
def test_a_frozen_camera_repeats_its_last_frame_and_timestamp_for_ever(latency):
    cam = _camera(freeze_after_frames=4, latency_frames=latency, fps=20.0)
    obs = [cam.capture() for _ in range(12)]
    last = obs[3]
    assert last.timestamp_s == max(0, 3 - latency) / 20.0
    assert all(o is last for o in obs[4:])
    assert len({o.timestamp_s for o in obs[:4]}) == 4 - latency
    assert cam.last_pose[0, 3] == pytest.approx(12e-4)  # the world moves on


@pytest.mark.parametrize(
    "params, field",
    [
        ({"latency_frames": -1}, "latency_frames"),
        ({"drop_fraction": 1.0}, "drop_fraction"),
        ({"drop_fraction": -0.1}, "drop_fraction"),
        ({"freeze_after_frames": 0}, "freeze_after_frames"),
        ({"fps": 0}, "fps"),
        ({"fps": float("inf")}, "fps"),
        ({"latency_frame": 1}, "latency_frame"),
    ],
)
def test_bad_timing_is_refused_naming_the_field(params, field):
    with pytest.raises(ValidationError, match=field):
        CounterConfig(**params)


# ---------------------------------------------------------------- on the simulated cameras


def _scene_mount():
    class Still:
        scene = Scene(np.array([[-0.1, -0.1, 1.0], [0.1, -0.1, 1.0], [0.1, 0.1, 1.1], [-0.1, 0.1, 0.9]]))

        def camera_pose(self):
            return np.eye(4)

    return Still()


def _untimed(cam):
    """The camera's own frames without the clock: its render at its mount's pose, as before the timing."""
    mount = cam._mount
    return lambda: cam.render(mount.camera_pose(), mount.scene)


@pytest.mark.parametrize("name", ["pinhole", "rendered", "pybullet-camera"])
def test_the_simulated_cameras_take_the_timing(name):
    cam = uvservo.make("cameras", name, fps=12.5, latency_frames=1, drop_fraction=0.2, freeze_after_frames=7)
    assert isinstance(cam, TimedCamera) and isinstance(cam.config, CameraTimingConfig)
    assert (cam.config.fps, cam.config.latency_frames, cam.config.drop_fraction, cam.config.freeze_after_frames) == (
        12.5, 1, 0.2, 7)
    with pytest.raises(ConfigError, match=r"camera '.*'\.latency_frames: .*greater than or equal to 0"):
        uvservo.make("cameras", name, latency_frames=-1)


@pytest.mark.parametrize("seed", [0, 11])
def test_pinhole_with_the_default_timing_is_bit_identical(seed):
    timed = PinholeCamera(noise_std_px=0.5, outlier_fraction=0.1)
    plain = PinholeCamera(noise_std_px=0.5, outlier_fraction=0.1)
    for cam in (timed, plain):
        cam.attach(_scene_mount())
        cam.reseed(seed)
    untimed = _untimed(plain)
    for n in range(30):
        a, b = timed.capture(), untimed()
        assert np.array_equal(a.points, b.points, equal_nan=True) and np.array_equal(a.ids, b.ids)
        assert a.timestamp_s == n / 30.0 and b.timestamp_s is None
    timed.reseed(seed)  # a new run: the clock starts again
    assert timed.capture().timestamp_s == 0.0


def test_rendered_with_the_default_timing_is_bit_identical():
    timed, plain = (uvservo.make("cameras", "rendered", image_noise_std=2.0, outlier_fraction=0.2) for _ in range(2))
    for cam in (timed, plain):
        cam.attach(_scene_mount())
        cam.reseed(7)
    untimed = _untimed(plain)
    for n in range(5):
        a, b = timed.capture(), untimed()
        assert np.array_equal(a.image, b.image) and a.timestamp_s == n / 30.0


def test_pinhole_latency_delivers_the_earlier_noisy_frames():
    timed, plain = PinholeCamera(noise_std_px=0.5, latency_frames=2), PinholeCamera(noise_std_px=0.5)
    for cam in (timed, plain):
        cam.attach(_scene_mount())
        cam.reseed(3)
    a = [timed.capture() for _ in range(8)]
    b = [plain.capture() for _ in range(8)]
    for n in range(8):
        assert np.array_equal(a[n].points, b[max(0, n - 2)].points)
        assert a[n].timestamp_s == max(0, n - 2) / 30.0


# ---------------------------------------------------------------- the loop's watchdog on a freezing camera


def _trifocal_b(*overrides):
    config = uvservo.load_config(CONFIGS / "trifocal_b.toml", ["run.progress=false", *overrides])
    pipeline = uvservo.Pipeline.from_config(config)
    return pipeline, pipeline.run(config.scenario)


def test_the_watchdog_stops_a_run_whose_pinhole_camera_freezes():
    pipeline, live = _trifocal_b("run.watchdog_s=0.5")
    assert live.status == "converged", live.reason
    frozen_pipeline, frozen = _trifocal_b("run.watchdog_s=0.5", "camera.freeze_after_frames=5")
    assert frozen.status == "stale_frames", frozen.reason
    assert frozen.reason.startswith("teaching:") and "run.watchdog_s = 0.5 s" in frozen.reason
    # frozen halfway through the loop: the run follows the live one, then stops within two commands (1 s each)
    halfway = pipeline.camera.frame_index - len(live.q) // 2
    _, late = _trifocal_b("run.watchdog_s=0.5", f"camera.freeze_after_frames={halfway}")
    assert late.status == "stale_frames" and not late.reason.startswith("teaching:"), late.reason
    assert 5 <= len(late.q) < len(live.q) - 5
    # up to the stop, the frames (the frozen one too) and so the joints are the live run's
    assert np.array_equal(np.array(late.q), np.array(live.q[: len(late.q)]))
    # without a watchdog the frozen camera is not noticed
    _, unwatched = _trifocal_b("camera.freeze_after_frames=5", "run.max_iterations=5")
    assert unwatched.status != "stale_frames"
