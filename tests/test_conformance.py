"""Every registered component passes the public conformance kit."""

from uvservo.testing import parametrize_with_checks


@parametrize_with_checks()
def test_registered_component_conforms(kind, component, check):
    check(kind, component)
