"""An example third-party uvservo plugin package.

It adds one Jacobian estimator, ``kernel-least-squares``
(:class:`uvservo_example.kernel_least_squares.KernelLeastSquaresJacobianEstimator`),
registered through the entry point group ``uvservo.jacobian_estimators`` in
this package's ``pyproject.toml``. Importing this package imports nothing
else: the registry imports the component's module when the name is first
loaded.
"""

__all__ = ["__version__"]

__version__ = "0.1.0"
