"""Figures of servo runs, laid out like the paper's Figs. 2-8 (needs matplotlib).

Every figure function takes a :class:`RunData` (the arrays of ``record.npz``
and the ``summary.json`` of a run written by ``uvservo run --out`` or
``uvservo reproduce``) and returns a :class:`matplotlib.figure.Figure` drawn
without pyplot, on the Agg canvas; :func:`save_figure` writes it as PNG and SVG.

- :func:`run_figure`: the four panels of Figs. 3-8: the camera path in 3-D
  with the initial and desired camera frustums, the image trajectories of
  the points, the feature MSE per iteration (log scale) and the joint angles;
- :func:`joint_velocity_figure`, :func:`nu_figure`: the commanded joint
  velocities, and nu (eq. 9) per iteration of one or more runs;
- :func:`tensor_elements_figure`: Fig. 2, the feature elements along a path,
  each normalized by its largest absolute value;
- :func:`image_comparison_figure`: Fig. 6, the image trajectories of runs side by side;
- :func:`plot_run`: all of a run's figures into a directory (``uvservo plot``).

The parts: :mod:`~uvservo.plotting.data` (reading and checking a run, the
pure helpers), :mod:`~uvservo.plotting.figures` (panels and figures),
:mod:`~uvservo.plotting.files` (writing them).
"""

from uvservo.plotting.data import PER_STEP, RunData, camera_frustum, feature_mse, path_length_m
from uvservo.plotting.figures import (
    camera_path_panel,
    equal_axes_3d,
    feature_error_panel,
    image_comparison_figure,
    image_panel,
    joint_panel,
    joint_velocity_figure,
    new_figure,
    nu_figure,
    run_figure,
    tensor_elements_figure,
)
from uvservo.plotting.files import plot_run, save_figure

__all__ = [
    "RunData",
    "PER_STEP",
    "camera_frustum",
    "feature_mse",
    "path_length_m",
    "run_figure",
    "joint_velocity_figure",
    "nu_figure",
    "tensor_elements_figure",
    "image_comparison_figure",
    "camera_path_panel",
    "image_panel",
    "feature_error_panel",
    "joint_panel",
    "save_figure",
    "plot_run",
    "new_figure",
    "equal_axes_3d",
]
