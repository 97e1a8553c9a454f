"""Random scenes and tensor comparisons for the geometry tests.

Views of a scene come from :mod:`uvservo.geometry.synthetic` (``camera_views``, ``path_views``).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from uvservo.geometry.synthetic import pinhole_camera


def tensor_distance(A, B) -> float:
    """Frobenius distance of two tensors up to scale and sign (both unit-normalized)."""
    A = np.asarray(A) / np.linalg.norm(A)
    B = np.asarray(B) / np.linalg.norm(B)
    return float(min(np.linalg.norm(A - B), np.linalg.norm(A + B)))


def best_distance(solutions, T) -> float:
    return min(tensor_distance(S, T) for S in solutions)


def random_cameras(rng, n=3, rot=0.3, trans=0.25):
    return [
        pinhole_camera(Rotation.from_rotvec(rng.normal(scale=rot, size=3)).as_matrix(),
                       rng.normal(scale=trans, size=3))
        for _ in range(n)
    ]


def random_points(rng, n):
    return rng.uniform([-0.3, -0.3, 0.8], [0.3, 0.3, 1.4], size=(n, 3))
