"""The package's estimator, loaded by name as a pipeline would load it, passes uvservo's conformance kit.

Run after ``pip install -e examples/plugin_package``: ``pytest examples/plugin_package``.
"""

import numpy as np

import uvservo
from uvservo.testing import parametrize_with_checks
from uvservo_example.kernel import secant_weights

KernelLeastSquares = uvservo.load("jacobian_estimators", "kernel-least-squares")


@parametrize_with_checks(
    [
        ("jacobian_estimators", KernelLeastSquares),
        ("jacobian_estimators", (KernelLeastSquares, {"forgetting": 1.0, "bandwidth_rad": 0.2, "memory_size": 20})),
    ]
)
def test_conformance(kind, component, check):
    check(kind, component)


def test_secant_weights():
    dq = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.2]])
    w = secant_weights(dq, np.array([0, 1, 2]), bandwidth_rad=0.1, forgetting=0.5)
    expected = [0.0, np.exp(-0.5) * 0.5 / 0.01, np.exp(-2.0) * 0.25 / 0.04]
    np.testing.assert_allclose(w, expected)
