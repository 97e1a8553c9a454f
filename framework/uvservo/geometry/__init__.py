"""Projective geometry of two and three views, as pure functions over numpy arrays.

Conventions (fixed; the servo loop depends on them):

* image points are ``(N, 2)`` float arrays in pixels, cameras ``(3, 4)``;
* a trifocal tensor is ``T`` of shape ``(3, 3, 3)``, ``T[i, j, k] = T_i^{jk}``;
  for ``P1 = [I|0], P2 = [A|a4], P3 = [B|b4]``: ``T_i = a_i b4^T - a4 b_i^T``;
  incidence ``[x2]_x (sum_i x1^i T_i) [x3]_x = 0``; vectorization ``T.reshape(27)``;
* ``x2^T F x1 = 0``, ``x2 ~ H x1``;
* every tensor / F / H returned is in pixel coordinates with unit Frobenius
  norm and its largest-magnitude element positive (see ``normalize_tensor``).

Bad input raises :class:`uvservo.errors.DegenerateGeometryError` naming the reason,
except in the ``*_raw`` kernels (``trifocal_raw``, ``fundamental_raw``,
``camera_centre_raw``): the unchecked, unnormalized fast path for callers that
check their cameras once and evaluate these at every servo step.
"""

from . import normalization as _normalization
from ._linalg import camera_centre_raw, fundamental_raw, trifocal_raw
from .frame import ProjectiveFrame, projective_frame, reprojection_errors
from .fundamental import (
    fundamental_eight_point,
    fundamental_epipoles,
    fundamental_from_cameras,
    fundamental_robust,
)
from .homography import (
    homography_dlt,
    homography_from_cameras,
    homography_from_fundamental,
    homography_ransac,
    homography_robust,
    homography_transfer_errors,
    planar_residual_px,
)
from .linear import trifocal_algebraic, trifocal_linear
from .normalization import (
    hartley_normalization,
    normalize_fundamental,
    normalize_homography,
    normalize_tensor,
    tensor_to_vector,
    vector_to_tensor,
)
from .ransac import trifocal_point_errors, trifocal_ransac, trifocal_refine
from .reconstruction import camera_centre, resect_camera, triangulate_points
from .sixpoint import select_trifocal_solution, six_point_cameras, trifocal_six_point
from .transfer import transfer_error, transfer_points
from .trifocal import (
    cameras_from_trifocal,
    fundamentals_from_trifocal,
    is_valid_trifocal,
    trifocal_epipoles,
    trifocal_from_cameras,
    trifocal_from_fundamental,
    trifocal_incidence_residuals,
    trifocal_validity_error,
)

__all__ = [
    "ProjectiveFrame",
    "projective_frame",
    "reprojection_errors",
    *_normalization.__all__,
    # unchecked kernels
    "trifocal_raw",
    "fundamental_raw",
    "camera_centre_raw",
    # trifocal tensor
    "trifocal_from_cameras",
    "trifocal_from_fundamental",
    "trifocal_epipoles",
    "cameras_from_trifocal",
    "fundamentals_from_trifocal",
    "trifocal_validity_error",
    "is_valid_trifocal",
    "trifocal_incidence_residuals",
    "transfer_points",
    "transfer_error",
    # estimation
    "trifocal_six_point",
    "six_point_cameras",
    "select_trifocal_solution",
    "trifocal_linear",
    "trifocal_algebraic",
    "trifocal_ransac",
    "trifocal_refine",
    "trifocal_point_errors",
    # two views
    "fundamental_eight_point",
    "fundamental_robust",
    "fundamental_epipoles",
    "fundamental_from_cameras",
    "homography_robust",
    "homography_from_cameras",
    "homography_from_fundamental",
    "homography_dlt",
    "homography_ransac",
    "homography_transfer_errors",
    "planar_residual_px",
    # reconstruction
    "camera_centre",
    "triangulate_points",
    "resect_camera",
]
