"""uvservo plot, run --save-images, the record's keys and the final nu in the CLI summary."""

import json
from pathlib import Path

import numpy as np
import pytest

import uvservo
from uvservo.cli import main
from uvservo.plotting import RunData, camera_frustum, feature_mse, path_length_m, plot_run

pytest.importorskip("matplotlib")

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "configs"
PER_STEP = ("t_s", "q", "s", "s_goal", "error", "points", "qdot", "step_time_s", "path_t")
TAUGHT = ("s_desired", "q_start", "q_desired", "points_initial", "points_desired", "ids")
TRUTH = ("true_T_world_cam", "true_T_world_cam_desired", "true_target_world")
PNG = b"\x89PNG\r\n\x1a\n"


def _run(tmp_path, config, *sets, images=None):
    out = tmp_path / "run"
    argv = ["run", str(EXAMPLES / config), "--out", str(out), "--set", "run.progress=false"]
    for s in sets:
        argv += ["--set", s]
    if images is not None:
        argv += ["--save-images", str(images)]
    code = main(argv)
    return code, out


def test_plot_writes_the_panels_of_a_run_and_nu_when_recorded(tmp_path, capsys):
    code, out = _run(
        tmp_path, "trifocal_b.toml", "run.record_reference_jacobian=true", "run.record_jacobian=true", "run.max_iterations=8"
    )
    text = capsys.readouterr().out
    assert code == 1, text  # stopped at the iteration cap
    assert "final nu" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["final_jacobian_error_nu"] >= 0
    assert main(["plot", str(out), "--out", str(tmp_path / "figs")]) == 0
    names = sorted(p.name for p in (tmp_path / "figs").iterdir())
    assert names == sorted(f"{stem}.{ext}" for stem in ("run", "joint_velocities", "nu") for ext in ("png", "svg"))
    for name in names:
        path = tmp_path / "figs" / name
        head = path.read_bytes()[:8]
        assert head == PNG if name.endswith(".png") else b"<?xml" in path.read_bytes()[:100]
    # without nu, no nu figure; the default directory is RUN_DIR/figures
    code, out2 = _run(tmp_path / "b", "trifocal_c.toml", "run.max_iterations=4")
    assert code == 1
    assert "final nu" not in capsys.readouterr().out
    paths = plot_run(out2)
    assert {p.name for p in paths} == {"run.png", "run.svg", "joint_velocities.png", "joint_velocities.svg"}
    assert all(p.parent == out2 / "figures" for p in paths)


def test_plot_of_a_directory_without_a_record_exits_2(tmp_path, capsys):
    assert main(["plot", str(tmp_path)]) == 2
    assert "no record.npz" in capsys.readouterr().err


@pytest.mark.parametrize("config, image_camera", [("trifocal_b.toml", False), ("trifocal_f_rendered.toml", True)])
def test_save_images_draws_the_view_with_points_and_goals(tmp_path, capsys, config, image_camera):
    import cv2

    code, out = _run(tmp_path, config, "run.max_iterations=6", images=5)
    text = capsys.readouterr().out
    assert code in (0, 1), text
    files = sorted((out / "images").glob("step_*.png"))
    steps = json.loads((out / "summary.json").read_text())["iterations"] + 1
    expected = sorted({k for k in range(steps) if k % 5 == 0} | {steps - 1})
    assert [int(f.stem.split("_")[1]) for f in files] == expected
    image = cv2.imread(str(files[0]))
    assert image.shape == (1000, 1000, 3)
    data = np.load(out / "record.npz")
    # a goal cross is drawn in red at every desired point, a green circle around every detected one
    for u, v in data["points_desired"]:
        patch = image[int(v) - 6 : int(v) + 7, int(u) - 6 : int(u) + 7].reshape(-1, 3).astype(int)
        assert np.any((patch[:, 2] > 200) & (patch[:, 1] < 120)), (u, v)
    green = (image[:, :, 1] > 180) & (image[:, :, 0] < 120) & (image[:, :, 2] < 120)
    for u, v in data["points"][0]:
        ring = green[int(v) - 12 : int(v) + 13, int(u) - 12 : int(u) + 13]
        assert ring.any(), (u, v)
    # the markers themselves: the image camera's own picture, or discs drawn from the points
    grey = (image[:, :, 0] == image[:, :, 1]) & (image[:, :, 1] == image[:, :, 2]) & (image[:, :, 0] > 100)
    assert grey.sum() > 6 * 50


def test_save_images_needs_out(capsys):
    assert main(["run", str(EXAMPLES / "trifocal_b.toml"), "--save-images", "5"]) == 2
    assert "--out" in capsys.readouterr().err


def test_record_keys_are_the_same_when_the_run_stops_at_teaching(tmp_path):
    def keys(*sets):
        config = uvservo.load_config(EXAMPLES / "trifocal_b.toml", ["run.progress=false", "robot.name='free-camera'", *sets])
        rec = uvservo.Pipeline.from_config(config).run(config.scenario)
        rec.save(tmp_path / rec.status)
        with np.load(tmp_path / rec.status / "record.npz") as data:
            return rec, {k: data[k].shape for k in data.files}

    ran, full = keys()
    # the goal is so close that points leave the desired view: the run ends at teaching
    stopped, empty = keys("scenario.translation_m=[0, 0, 0.8]")
    assert ran.status == "converged" and stopped.status == "lost_features" and stopped.iterations == 0
    assert set(full) == set(empty) >= {*PER_STEP, "explorations", *TAUGHT, *TRUTH}
    K = len(ran.q)
    for key in PER_STEP:
        assert full[key][0] == K and empty[key][0] == 0, key
        assert len(full[key]) == len(empty[key]), key  # the same number of dimensions
    assert empty["q"] == (0, 6) and empty["true_T_world_cam"] == (0, 4, 4)
    assert empty["explorations"] == (0,)
    # J and nu are keys when recorded, whether or not the run got to a step
    _, with_j = keys("run.record_jacobian=true", "run.record_reference_jacobian=true", "scenario.translation_m=[0, 0, 0.8]")
    assert with_j["J"][0] == 0 and with_j["nu"] == (0,)


def test_rundata_and_the_pure_helpers():
    T = np.eye(4)
    K = np.array([[800.0, 0, 500], [0, 800, 500], [0, 0, 1]])
    c = camera_frustum(T, K, (1000, 1000), 0.8)
    np.testing.assert_allclose(c[0], 0)
    np.testing.assert_allclose(c[1], [-0.5, -0.5, 0.8])
    np.testing.assert_allclose(c[3], [0.5, 0.5, 0.8])
    e = np.array([[1.0, 1.0], [0.5, -0.5], [np.nan, np.nan]])
    np.testing.assert_allclose(feature_mse(e)[:2], [1.0, 0.25])
    assert np.isnan(feature_mse(e)[2])
    poses = np.repeat(np.eye(4)[None], 3, axis=0)
    poses[1, :3, 3] = [0.3, 0.4, 0]
    poses[2, :3, 3] = [0.3, 0.4, 1.0]
    assert path_length_m(poses) == pytest.approx(1.5)
    config = uvservo.load_config(EXAMPLES / "trifocal_b.toml", ["run.progress=false", "run.max_iterations=3"])
    run = RunData.from_record(uvservo.Pipeline.from_config(config).run(config.scenario), "B")
    assert run.steps == 4 and run.has_truth
    assert "least-squares" in run.title() and "beta = 0.5" in run.title()


def _outside(fig) -> list[str]:
    """The axis labels and axes that leave the figure (drawn once to measure)."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    W, H = fig.bbox.width, fig.bbox.height
    out = []
    for i, ax in enumerate(fig.axes):
        for axis in (ax.xaxis, ax.yaxis):
            label = axis.label
            if label.get_text():
                b = label.get_window_extent(renderer)
                if b.x0 < 0 or b.x1 > W or b.y0 < 0 or b.y1 > H:
                    out.append(f"axes {i}: '{label.get_text()}' at {b}")
        b = ax.get_tightbbox(renderer)
        if b.x0 < -1 or b.x1 > W + 1:
            out.append(f"axes {i}: tick labels at x {b.x0:.0f} .. {b.x1:.0f} of {W:.0f}")
    return out


@pytest.mark.parametrize("config, sets", [
    ("trifocal_b.toml", ["run.record_reference_jacobian=true", "run.record_jacobian=true"]),
    ("ibvs_translation_b.toml", []),
])
def test_no_axis_label_of_plot_run_s_figures_is_clipped(config, sets):
    from uvservo.plotting import joint_velocity_figure, nu_figure, run_figure

    cfg = uvservo.load_config(EXAMPLES / config, ["run.progress=false", "run.max_iterations=12", *sets])
    run = RunData.from_record(uvservo.Pipeline.from_config(cfg).run(cfg.scenario), "B")
    for fig in (run_figure(run), joint_velocity_figure(run), nu_figure([run])):
        assert _outside(fig) == []
