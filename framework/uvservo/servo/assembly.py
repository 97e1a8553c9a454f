"""Six components, one per role, each checked against its role's interface: what a pipeline and a servo hold."""

from __future__ import annotations

from typing import Any

from uvservo.config import RunConfig
from uvservo.interfaces import Camera, ControlLaw, FeatureExtractor, JacobianEstimator, ProjectiveFeature, Robot
from uvservo.kinds import KINDS

from .safety import check_roles, describe_component

__all__ = ["Assembly"]


class Assembly:
    """The six components by role, with the run settings.

    Parameters
    ----------
    robot, camera, extractor, feature, estimator, control : components
        Instances of the six interfaces; another object is a ConfigError
        naming the role and the interface expected.
    run : RunConfig, optional
        Loop settings (iterations, tolerance, seed, ...).
    names : dict, optional
        Registry names of the components by role, for messages and records.
    """

    def __init__(
        self,
        robot: Robot,
        camera: Camera,
        extractor: FeatureExtractor,
        feature: ProjectiveFeature,
        estimator: JacobianEstimator,
        control: ControlLaw,
        run: RunConfig | None = None,
        names: dict[str, str] | None = None,
    ):
        check_roles(type(self).__name__, robot=robot, camera=camera, extractor=extractor, feature=feature,
                    estimator=estimator, control=control)
        self.robot, self.camera, self.extractor = robot, camera, extractor
        self.feature, self.estimator, self.control = feature, estimator, control
        self.run_config = run or RunConfig()
        self.names = dict(names or {})

    @property
    def components(self) -> dict[str, Any]:
        """The six components by role, in the order of the kinds."""
        return {k.table: getattr(self, k.table) for k in KINDS}

    def describe(self, role: str) -> str:
        """How messages name the component of ``role``: ``"the control law 'proportional' (ProportionalControlLaw)"``."""
        return describe_component(role, getattr(self, role), self.names.get(role))
