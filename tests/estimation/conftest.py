"""Fixtures for the Jacobian estimation tests."""

import pytest
from estimation_helpers import ESTIMATORS


@pytest.fixture(params=list(ESTIMATORS))
def estimator_name(request) -> str:
    return request.param
