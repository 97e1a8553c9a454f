"""Trifocal-tensor features of the initial, current and desired views (the paper's)."""

from __future__ import annotations

import math

from typing import Literal

import numpy as np
from pydantic import Field, field_validator

from uvservo.errors import DegenerateGeometryError
from uvservo.geometry import trifocal_raw, trifocal_six_point

from ._frame import FrameFeature, FrameFeatureConfig

__all__ = ["TrifocalFeature", "TrifocalFeatureConfig"]


def _apply(N: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Points ``x (N, 2)`` under the similarity ``N (3, 3)``."""
    return np.asarray(x, float) @ N[:2, :2].T + N[:2, 2]


class TrifocalFeatureConfig(FrameFeatureConfig):
    method: Literal["resection", "six-point"] = Field(
        "resection",
        description=(
            "'resection': the current camera is resected in the projective frame fixed at teaching, "
            "well-posed at the start and the goal; 'six-point': the paper's per-step six-point "
            "estimate, which degenerates as the current view nears the initial or desired one and then "
            "falls back to resection"
        ),
    )
    elements: Literal["auto", "endpoints", "all"] | tuple[int, ...] = Field(
        "auto",
        description=(
            "'auto' drops elements that are zero in every teaching view (initial, desired and auxiliary): "
            "identically zero near the path; 'endpoints' drops those zero in the initial and desired "
            "tensors, the paper's rule (e.g. for rotations about and translations along the optical axis), "
            "which also drops their sensitivity to other motions; 'all' keeps 27; or explicit indices "
            "into T.reshape(27)"
        ),
    )
    zero_tolerance: float = Field(1e-9, gt=0, description="|element| below this counts as zero in 'auto'")

    @field_validator("elements")
    @classmethod
    def _check_elements(cls, value):
        if isinstance(value, tuple):
            bad = [i for i in value if not 0 <= i < 27]
            if bad or not value:
                found = f"{bad[0]!r} is out of range" if bad else "none are given"
                raise ValueError(
                    f"explicit elements are indices into T.reshape(27), each in 0..26 (at least one); {found}"
                )
        return value


class TrifocalFeature(FrameFeature):
    """``s``: elements of the unit-norm trifocal tensor ``T(initial, current, desired)``.

    Tensors are in pixel coordinates, scaled to unit Frobenius norm, with the
    sign fixed by cheirality; the vectorization is ``T.reshape(27)``
    (``T[i, j, k] = T_i^{jk}``). ``s_desired`` is ``T(initial, desired,
    desired)``, from the teaching frame (six points in two views do not
    determine it).
    """

    Config = TrifocalFeatureConfig
    planar_undetermined = "the trifocal tensor of (initial, current, desired)"

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        self.fallbacks = 0

    def values(self, P_current):
        T = self._tensor_map @ P_current.reshape(12)
        return T / math.sqrt(float(T @ T))  # np.sqrt of the scalar, without the ufunc's call overhead

    def select_elements(self, full_views):
        c = self.config
        if c.elements == "all":
            return np.arange(27)
        if c.elements in ("auto", "endpoints"):
            views = full_views if c.elements == "auto" else full_views[:2]
            zero = np.all(np.abs(np.asarray(views)) < c.zero_tolerance, axis=0)
            return np.flatnonzero(~zero)
        return np.array(sorted(set(c.elements)))

    def start(self, initial, desired, auxiliary=()):
        self.fallbacks = 0
        return super().start(initial, desired, auxiliary)

    def fix_frame(self):
        # T(P_i, P_c, P_d) is linear in P_c: a (27, 12) map, fixed for the run
        basis = np.eye(12).reshape(12, 3, 4)
        self._tensor_map = trifocal_raw(self.P_initial, basis, self.P_desired).reshape(12, 27).T

    def compute(self, initial, current, desired):
        if self.config.method == "resection":
            return super().compute(initial, current, desired)
        return self._six_point(initial, current, desired)[self.selected]

    def view_features(self, initial, views, desired):
        if self.config.method == "resection":
            return super().view_features(initial, views, desired)
        return [self.compute(initial, v, desired) for v in views]

    def _six_point(self, initial, current, desired):
        # the candidate (of up to three) nearest the frame's estimate: continuity
        # with the previous step alone picked wrong roots on E
        reference = self.values(self.camera(current))
        try:
            # in the feature's coordinates: the views under the fixed normalizations
            candidates = trifocal_six_point(
                _apply(self._N_initial, initial), _apply(self._N_current, current), _apply(self._N_current, desired)
            )
        except DegenerateGeometryError:
            self.fallbacks += 1
            full = self.values(self.camera(current))
        else:
            flat = np.array([T.reshape(27) for T in candidates])
            flat *= np.where(flat @ reference >= 0, 1.0, -1.0)[:, None]
            full = flat[int(np.argmin(np.linalg.norm(flat - reference, axis=1)))]
        return full
