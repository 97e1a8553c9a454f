"""When the loop re-measures the Jacobian by exploratory motions, and how many times it may.

The estimator asks through :meth:`~uvservo.interfaces.JacobianEstimator.needs_exploration`;
the loop adds two triggers of its own (``run.explore_on_error_growth``,
``run.explore_on_stall_steps``) and a cap on the episodes a run may spend
(``run.max_explorations``). A calibrated (analytic) estimator never explores.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from uvservo.config import RunConfig
from uvservo.interfaces import JacobianEstimator

__all__ = ["ExplorationPolicy", "NeverExplore", "exploration_policy", "EXPLORE", "DECLINE"]

EXPLORE: Literal["explore"] = "explore"
DECLINE: Literal["decline"] = "decline"

#: a fall of the feature error below this fraction of its best counts as progress
_PROGRESS = 0.95


class ExplorationPolicy:
    """Decides, once per step, whether the loop runs an exploration episode.

    Parameters
    ----------
    on_error_growth : bool
        Explore whenever the feature error grew since the previous step.
    stall_steps : int or None
        Explore when the feature error has not fallen 5 % below its best for
        this many steps (then count again); None: never for a stall.
    max_explorations : int or None
        Episodes a run may spend, the first included; later requests are
        declined. None: no cap.
    """

    def __init__(self, on_error_growth: bool = False, stall_steps: int | None = None, max_explorations: int | None = None):
        self.on_error_growth, self.stall_steps, self.max_explorations = on_error_growth, stall_steps, max_explorations
        self.reset()

    @classmethod
    def from_config(cls, run: RunConfig) -> "ExplorationPolicy":
        return cls(run.explore_on_error_growth, run.explore_on_stall_steps, run.max_explorations)

    def reset(self) -> None:
        """Start a run: no error seen yet."""
        self._previous = np.inf
        self._best, self._since_best = np.inf, 0

    def decide(
        self, k: int, feature_error: float, estimator: JacobianEstimator, q: np.ndarray, episodes: int
    ) -> Literal["explore", "decline"] | None:
        """At step ``k`` with feature error ``|s - s*|``, joints ``q (n,)`` and ``episodes`` run so far:
        :data:`EXPLORE`, :data:`DECLINE` (asked for past the cap) or None.

        The estimator is asked only when neither trigger of the loop fired.
        """
        grew = self.on_error_growth and k > 0 and feature_error > self._previous
        self._previous = feature_error
        if feature_error < _PROGRESS * self._best:
            self._best, self._since_best = feature_error, 0
        else:
            self._since_best += 1
        stalled = self.stall_steps is not None and self._since_best >= self.stall_steps
        if stalled:
            self._since_best = 0
        if not (grew or stalled or estimator.needs_exploration(q)):
            return None
        if self.max_explorations is None or episodes < self.max_explorations:
            return EXPLORE
        return DECLINE


class NeverExplore(ExplorationPolicy):
    """The policy of an analytic estimator: its Jacobian comes from the model, never from motions."""

    def decide(self, k, feature_error, estimator, q, episodes) -> None:
        return None


def exploration_policy(run: RunConfig, analytic: bool = False) -> ExplorationPolicy:
    """The policy ``run`` asks for; :class:`NeverExplore` for an analytic estimator."""
    return NeverExplore() if analytic else ExplorationPolicy.from_config(run)
