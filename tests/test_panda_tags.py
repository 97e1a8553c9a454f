"""examples/configs/panda_tags.toml: the Panda in PyBullet, eye-in-hand, the tag box, apriltag, trifocal, least
squares, on a motion like the paper's F (170 deg about and 0.4 m along the optical axis).

Its kinematic equivalent (the same scenario, robot and servo through the pinhole camera and the projected points)
runs in seconds and checks the geometry the config was chosen for: the whole box in view at the start and the
goal, every tag large enough for the extractor, and the tags in view over the whole motion. The rendered run
itself (TinyRenderer and the apriltag extractor) takes minutes and is marked slow.
"""

import tomllib
from pathlib import Path

import numpy as np
import pytest

import uvservo
from uvservo import Pipeline

CONFIG = Path(__file__).resolve().parents[1] / "examples" / "configs" / "panda_tags.toml"

#: the apriltag extractor's smallest reliable tag side, px (it finds tags down to about 20 px)
MIN_TAG_SIDE_PX = 25.0


def _run(path: Path, overrides: list[str]):
    config = uvservo.load_config(path, ["run.progress=false", *overrides])
    rec = Pipeline.from_config(config).run(config.scenario)
    return config, rec


def _kinematic_config(tmp_path: Path) -> Path:
    """The config with the pinhole camera (its intrinsics and image size kept, the renderer's settings dropped)
    and the projected points in place of the rendering and the apriltag extractor."""
    data = tomllib.loads(CONFIG.read_text())
    keep = {"focal_length_px", "image_width_px", "image_height_px", "principal_point_px", "distortion"}
    camera = {k: v for k, v in data["camera"].items() if k in keep}
    lines = []
    for section, values in {**data, "camera": {**camera, "name": "pinhole"}, "extractor": {"name": "projected"}}.items():
        lines.append(f"[{section}]")
        lines += [f"{key} = {_toml_value(value)}" for key, value in values.items()]
    path = tmp_path / "panda_tags_kinematic.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)


def _tag_sides_px(points: np.ndarray) -> np.ndarray:
    """Side lengths (n_tags, 4) of every tag's quadrilateral, from corners (4 n_tags, 2) ordered by id."""
    quads = np.asarray(points, dtype=float).reshape(-1, 4, 2)
    return np.linalg.norm(quads - np.roll(quads, 1, axis=1), axis=2)


def _assert_converged(rec) -> None:
    assert rec.status == "converged", rec.reason
    assert rec.final_position_error_m < 2e-3
    assert rec.final_rotation_error_deg < 0.2
    assert 1 <= len(rec.explorations) <= 3
    assert not rec.points_left_image


@pytest.mark.parametrize("seed", [0, 1])
def test_the_kinematic_equivalent_converges_with_the_box_in_view(tmp_path, seed):
    config, rec = _run(_kinematic_config(tmp_path), [f"run.seed={seed}"])
    _assert_converged(rec)
    width, height = config.camera.image_width_px, config.camera.image_height_px
    # the whole box in view, 20 px inside the border, at the start, the goal and every step between
    views = [rec.points_initial, rec.points_desired, *rec.points]
    for pts in views:
        assert np.all(np.isfinite(pts))
        assert np.all(pts >= 20.0) and np.all(pts[:, 0] <= width - 20.0) and np.all(pts[:, 1] <= height - 20.0)
    # every tag large enough for the extractor where it is smallest (the start) and at the goal
    assert _tag_sides_px(rec.points_initial).min() > MIN_TAG_SIDE_PX
    assert _tag_sides_px(rec.points_desired).min() > MIN_TAG_SIDE_PX
    # the motion asked for: a roll like F's, with an approach toward the target
    assert abs(config.scenario.rotation_deg[2]) >= 170.0
    assert config.scenario.translation_m[2] >= 0.4


@pytest.mark.slow
def test_the_rendered_tag_box_run_converges_within_three_explorations():
    config, rec = _run(CONFIG, [])
    assert config.camera.name == "pybullet-camera" and config.extractor.name == "apriltag"
    _assert_converged(rec)
    # every tag's four corners found in every view of the loop
    assert all(np.all(np.isfinite(p)) for p in rec.points)
