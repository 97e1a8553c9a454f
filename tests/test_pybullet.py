"""The PyBullet PUMA 560 and camera: same kinematics as the DH model, and F converging on rendered images."""

from pathlib import Path

import numpy as np
import pytest

import uvservo
from uvservo import Pipeline
from uvservo.sim import Scene
from uvservo.math.scenario import DEFAULT_TARGET_POINTS_M
from uvservo.math.transforms import euler_xyz_deg, make_transform

CONFIG = Path(__file__).resolve().parents[1] / "examples" / "configs" / "pybullet_f.toml"


def test_pybullet_forward_kinematics_matches_the_dh_model():
    pb = uvservo.make("robots", "pybullet-puma560")
    dh = uvservo.make("robots", "puma560")
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = pb.q_start + rng.uniform(-0.6, 0.6, 6)
        pb.reset(q)
        dh.reset(q)
        # PyBullet keeps link poses in single precision
        assert np.abs(pb.camera_pose() - dh.camera_pose()).max() < 1e-6


def test_dynamic_mode_tracks_the_commanded_velocity():
    robot = uvservo.make("robots", "pybullet-puma560", mode="dynamic")
    robot.reset(robot.q_start)
    qdot = np.array([0.05, -0.03, 0.02, 0.04, -0.05, 0.1])
    robot.apply_velocity(qdot, 0.5)
    assert np.allclose(robot.q - robot.q_start, 0.5 * qdot, atol=2e-3)


def test_rendered_markers_are_found_where_the_pinhole_model_projects_them():
    cam = uvservo.make("cameras", "pybullet-camera")
    pinhole = uvservo.make("cameras", "pinhole")
    blobs = uvservo.make("feature_extractors", "blobs")
    scene = Scene(DEFAULT_TARGET_POINTS_M)
    for k in range(4):
        T = make_transform(euler_xyz_deg([k, -2 * k, 40 * k]), [0.01 * k, -0.01 * k, 0.1 * k])
        found = blobs.extract(cam.render(T, scene))
        assert not found.missing.any()
        # a sphere's silhouette centroid, without anti-aliasing
        assert np.max(np.linalg.norm(found.xy - pinhole.render(T, scene).points, axis=1)) < 0.3


@pytest.mark.parametrize("mode", ["kinematic", "dynamic"])
def test_f_converges_in_pybullet(mode):
    overrides = [
        "run.progress=false",
        f"robot.mode='{mode}'",
        # a 500 px image renders four times faster; the tolerance scales with it
        "camera.image_width_px=500",
        "camera.image_height_px=500",
        "camera.focal_length_px=400",
        "camera.marker_radius_m=0.02",  # more pixels per marker at the lower resolution
        "run.tolerance_px=0.15",
    ]
    config = uvservo.load_config(CONFIG, overrides)
    rec = Pipeline.from_config(config).run(config.scenario)
    assert rec.status == "converged", rec.reason
    assert rec.final_position_error_m < 1e-3
    assert rec.final_rotation_error_deg < 0.1
    assert not rec.points_left_image
    assert rec.max_retreat_m < 0.25


def test_supersampled_markers_are_within_a_tenth_of_a_pixel_of_the_projection():
    cam = uvservo.make("cameras", "pybullet-camera", supersampling=2)
    pinhole = uvservo.make("cameras", "pinhole")
    blobs = uvservo.make("feature_extractors", "blobs")
    scene = Scene(DEFAULT_TARGET_POINTS_M)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(6):  # the paper's distances: the target about 1 m ahead, rolls of any size
        T = make_transform(euler_xyz_deg(rng.uniform(-10, 10, 3) + [0, 0, rng.uniform(-180, 180)]), rng.uniform(-0.1, 0.1, 3) * [1, 1, 2])
        found = blobs.extract(cam.render(T, scene))
        worst = max(worst, float(np.max(np.linalg.norm(found.xy - pinhole.render(T, scene).points, axis=1))))
    assert worst < 0.1


def test_the_reference_config_converges_on_f_from_rendered_images_with_three_episodes_at_most():
    config = uvservo.load_config(Path(__file__).resolve().parents[1] / "examples" / "configs" / "reference.toml",
                                 ["run.progress=false"])
    assert config.robot.name == "pybullet-puma560" and config.camera.name == "pybullet-camera"
    rec = Pipeline.from_config(config).run()
    assert rec.status == "converged", rec.reason
    assert rec.final_position_error_m < 2e-3 and rec.final_rotation_error_deg < 0.2
    assert len(rec.explorations) <= 3 and not rec.points_left_image


@pytest.mark.parametrize("experiment", ["b", "d"])
def test_the_reference_config_converges_on_b_and_d_measuring_the_rendering_error_by_dithering(experiment):
    # rendered centroids are off the projection differently at every pose and identically in every still
    # frame: only the dithered views at teaching show that error, and the features are whitened by it
    paper = uvservo.load_config(Path(__file__).resolve().parents[1] / "examples" / "configs" / f"trifocal_{experiment}.toml")
    config = uvservo.load_config(Path(__file__).resolve().parents[1] / "examples" / "configs" / "reference.toml",
                                 ["run.progress=false"])
    rec = Pipeline.from_config(config).run(paper.scenario)
    assert rec.settings["frame_noise_px"] == 0.0 and 0.01 < rec.noise_px < 0.2
    assert rec.status == "converged", rec.reason
    assert rec.final_position_error_m < 2e-3 and rec.final_rotation_error_deg < 0.2
    assert len(rec.explorations) <= 3 and not rec.points_left_image


def test_paper_d_converges_in_pybullet_while_marker_4_hides_marker_5():
    from uvservo.study.reproduce import ROBOTS

    config = uvservo.load_config(Path(__file__).resolve().parents[1] / "examples" / "configs" / "trifocal_d.toml",
                                 [*ROBOTS["pybullet"], "run.progress=false"])
    rec = Pipeline.from_config(config).run()
    assert rec.status == "converged", rec.reason
    assert rec.final_position_error_m < 2e-3 and rec.final_rotation_error_deg < 0.2
    points = np.asarray(rec.points)
    hidden = np.flatnonzero(np.isnan(points[:, 5, 0]))
    assert hidden.size > 0, "on D's way marker 4 passes in front of marker 5"
    assert not np.isnan(points[:, :5]).any()
