"""Feature whitening: features in coordinates where their measured noise is the same in every direction.

The trifocal features of one frame are noisy mostly along a few directions
(with 0.5 px on six points, one direction carries most of the variance). A
control law and an estimator that weigh every feature direction alike then
follow that noise. Teaching measures the covariance ``C (M, M)`` of the
features of still frames; the loop works in the coordinates ``L s`` with
``L = c (C + eps I)^(-1/2)``, in which the noise is white: the Moore-Penrose
law on them is the minimum-variance (Gauss-Markov) law on the raw features.
``c`` keeps the total noise variance as it was, ``eps`` bounds the weights.
"""

from __future__ import annotations

import numpy as np

__all__ = ["FeatureWhitening"]


class FeatureWhitening:
    """A fixed linear change of feature coordinates, ``s -> L s``.

    Parameters
    ----------
    L : (M, M) array
    """

    def __init__(self, L: np.ndarray):
        self.L = np.asarray(L, dtype=float)

    @classmethod
    def from_samples(cls, features: np.ndarray, floor: float = 1e-3) -> "FeatureWhitening | None":
        """From features ``(K, M)`` of still frames (rows centred per group by the caller); None without noise.

        The eigenvalues of ``C`` are floored at ``floor`` times their mean, so
        no direction weighs more than ``1 / sqrt(floor)`` times an average one.
        """
        features = np.asarray(features, dtype=float)
        C = features.T @ features / max(len(features) - 1, 1)
        mean = float(np.trace(C)) / C.shape[0]
        if not mean > 0:
            return None
        w, V = np.linalg.eigh(C)
        w = np.maximum(w, floor * mean)
        L = (V / np.sqrt(w)) @ V.T * np.sqrt(mean)
        return cls(L)

    def __call__(self, s: np.ndarray) -> np.ndarray:
        return self.L @ s
