"""Epipolar features: fundamental matrices and epipoles of (initial, current) and (current, desired)."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from uvservo.geometry import camera_centre_raw, fundamental_raw

from ._frame import FrameFeature, FrameFeatureConfig

__all__ = ["EpipolarFeature", "EpipolarFeatureConfig"]


class EpipolarFeatureConfig(FrameFeatureConfig):
    epipoles: bool = Field(True, description="append the four epipoles to the two fundamental matrices")


class EpipolarFeature(FrameFeature):
    """``s = [vec F(i, c), vec F(c, d), e_i(c), e_c(i), e_c(d), e_d(c)]``.

    ``F(a, b)`` satisfies ``x_b^T F x_a = 0``; ``e_a(b)`` is the image of
    camera b's centre in view a. All are computed from cameras in the frame
    fixed at teaching, in pixel coordinates, with cheirality-fixed signs.
    They are *not* scaled to unit norm: ``F(c, d)`` and the epipoles of
    (c, d) vanish at the goal, where a unit-norm fundamental matrix is
    undefined; the frame's fixed camera scale keeps them continuous.
    """

    Config = EpipolarFeatureConfig
    planar_undetermined = "the fundamental matrices (and epipoles) of (initial, current) and (current, desired)"

    def start(self, initial, desired, auxiliary=()):
        self._scale = 1.0
        s_d = super().start(initial, desired, auxiliary)
        # a scale fixed once per run so that features are of order one
        scale = float(np.max(np.abs(self.values(self.camera(np.asarray(initial, float))))))
        self._scale = 1.0 / scale if scale > 0 else 1.0
        return s_d * self._scale

    def values(self, P_current):
        P_i, P_d = self.P_initial, self.P_desired
        parts = [fundamental_raw(P_i, P_current).reshape(9), fundamental_raw(P_current, P_d).reshape(9)]
        if self.config.epipoles:
            C_i, C_c, C_d = camera_centre_raw(P_i), camera_centre_raw(P_current), camera_centre_raw(P_d)
            parts += [P_i @ C_c, P_current @ C_i, P_current @ C_d, P_d @ C_c]
        return np.concatenate(parts) * self._scale
