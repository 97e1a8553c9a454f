"""The camera intrinsics a calibrated component assumes, as config fields shared by the baselines."""

from __future__ import annotations

from pydantic import Field

from uvservo.config import ComponentConfig

__all__ = ["IntrinsicsConfig"]


class IntrinsicsConfig(ComponentConfig):
    """Focal length and principal point; the defaults are those of the ``pinhole`` camera."""

    focal_length_px: float = Field(
        800.0, gt=0, description="calibration assumed (intrinsics): focal length, pixels; default: the pinhole camera's"
    )
    principal_point_px: tuple[float, float] = Field(
        (500.0, 500.0),
        description="calibration assumed (intrinsics): principal point (cx, cy), pixels; default: the centre of the "
        "pinhole camera's 1000 x 1000 image",
    )
