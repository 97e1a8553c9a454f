"""Public conformance kit for uvservo components.

Every registered component passes these checks in uvservo's own test suite;
a plugin author runs the same suite on theirs::

    from uvservo.testing import check_component
    check_component("jacobian_estimators", MyEstimator)

or, with one pytest id per (component, check), such as
``jacobian_estimator-MyEstimator-reset``::

    from uvservo.testing import parametrize_with_checks

    @parametrize_with_checks([("jacobian_estimators", MyEstimator)])
    def test_conformance(kind, component, check):
        check(kind, component)

A check takes ``(kind, component)`` and raises ``AssertionError`` naming
what is wrong. ``component`` is a class (built from its default config), a
``(class, params)`` pair, or an instance (rebuilt from its class and config
for each check, so checks do not disturb one another). A component that
declares ``required_resources`` (a driver, a device handle) is built with
the ``resources`` given to :func:`check_component` or
:func:`parametrize_with_checks`; without them its checks fail (or, under
pytest, are skipped) with a message naming the missing resource. Simulated
robots and cameras (:mod:`uvservo.sim`) get the checks of their simulation
side too. When a component fails :func:`check_interface`, the other checks
of it are skipped rather than failing again for the same reason.

The checks by kind are :data:`CHECKS`, keyed by the kinds of
:data:`uvservo.kinds.KINDS`; they live in :mod:`.common` (every kind),
:mod:`.robots`, :mod:`.sensing` (cameras, extractors), :mod:`.features`
and :mod:`.estimation` (estimators, control laws). The estimator and
control-law checks run with each number of joints of :data:`JOINT_COUNTS`
(six, and a redundant arm's seven), so a component that assumes six fails.
"""

from __future__ import annotations

from uvservo.geometry.synthetic import synthetic_views

from . import common, estimation, features, robots, sensing
from ._subject import MissingResourceError
from .common import (
    check_close,
    check_config_model,
    check_default_construction,
    check_interface,
    check_unknown_parameter_rejected,
)
from .estimation import (
    JOINT_COUNTS,
    check_analytic_estimator,
    check_control_constrain,
    check_control_converges_on_linear_plant,
    check_control_rejects_bad_shapes,
    check_control_zero_error,
    check_estimator_recovers_linear_map,
    check_estimator_rejects_bad_shapes,
    check_estimator_reset,
)
from .features import check_feature_continuity, check_feature_goal, check_feature_lost_points
from .robots import (
    check_robot_joint_limits,
    check_robot_rejects_bad_command,
    check_robot_state,
    check_robot_velocity_integration,
    check_simulated_robot_pose_and_ik,
)
from .sensing import check_camera_capture, check_camera_deterministic, check_camera_projection, check_extractor_output
from .suite import CHECKS, check_component, check_id, component_checks, parametrize_with_checks, registered_components

__all__ = [
    "CHECKS",
    "MissingResourceError",
    "check_component",
    "check_id",
    "component_checks",
    "parametrize_with_checks",
    "registered_components",
    "synthetic_views",
    *common.__all__,
    *robots.__all__,
    *sensing.__all__,
    *features.__all__,
    *estimation.__all__,
]
