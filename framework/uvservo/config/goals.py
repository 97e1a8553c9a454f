"""Random goals as scenarios: :func:`uvservo.math.goals.sample_goals` made into :class:`ScenarioConfig` s."""

from __future__ import annotations

import numpy as np

from uvservo.math.goals import sample_goals

from .models import ScenarioConfig

__all__ = ["random_goals"]


def random_goals(n: int, seed: int, **kwargs) -> list[ScenarioConfig]:
    """``n`` goals as :class:`ScenarioConfig` (keyword arguments as :func:`uvservo.math.goals.sample_goals`)."""
    samples = sample_goals(n, seed, **kwargs)
    points_m = kwargs.get("points_m")
    points = None if points_m is None else tuple(tuple(float(v) for v in p) for p in np.asarray(points_m, float))
    return [
        ScenarioConfig(
            rotation_deg=tuple(float(v) for v in r),
            translation_m=tuple(float(v) for v in t),
            pivot=samples.pivot,
            points_m=points,
        )
        for r, t in zip(samples.rotation_deg, samples.translation_m)
    ]
