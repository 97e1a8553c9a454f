"""Pass-through extractor for cameras that already return projected points."""

from __future__ import annotations

import numpy as np

from uvservo.config import ComponentConfig
from uvservo.interfaces import FeatureExtractor, ImagePoints, Observation

__all__ = ["ProjectedFeatureExtractor", "ProjectedFeatureExtractorConfig"]


class ProjectedFeatureExtractorConfig(ComponentConfig):
    pass


class ProjectedFeatureExtractor(FeatureExtractor):
    """Returns the observation's projected points with their ids; NaN rows are missing."""

    Config = ProjectedFeatureExtractorConfig

    def extract(self, observation: Observation) -> ImagePoints:
        if observation.points is None or observation.ids is None:
            raise ValueError(
                "The 'projected' extractor needs an observation with points and ids "
                "(a point camera such as 'pinhole'); got an observation without points"
            )
        return ImagePoints(xy=np.asarray(observation.points, float), ids=observation.ids)
