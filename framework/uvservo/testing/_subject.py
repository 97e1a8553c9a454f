"""The component under check: its class, its parameters and the runtime resources to build it with."""

from __future__ import annotations

from typing import Any, Callable, Mapping

from uvservo.interfaces import Component

__all__ = ["Subject", "MissingResourceError", "subject", "build", "component_class", "fail", "close_quietly"]

#: resources the kit is given: a mapping of names to objects, or a function returning a fresh one per component
Resources = Mapping[str, Any] | Callable[[], Mapping[str, Any]] | None


class MissingResourceError(AssertionError):
    """The component needs a runtime resource that the kit was not given (under pytest: a skip naming it)."""


class Subject:
    """A component under check: its class, the parameters to build it with, and the resources it may need.

    Parameters
    ----------
    component : class, (class, params) pair, instance or Subject
    resources : mapping or callable, optional
        Runtime resources by name (a driver, a device handle), passed to a
        class that declares ``required_resources``; a callable returns a
        fresh mapping for every component built. An instance's own
        resources are used when none are given.
    name : str, optional
        The component's name in test ids (its registry name); the class name when omitted.
    """

    def __init__(self, component: Any, resources: Resources = None, name: str | None = None):
        if isinstance(component, Subject):
            self.cls, self.params = component.cls, component.params
            resources = component.resources if resources is None else resources
            name = name or component.name
        elif isinstance(component, tuple) and len(component) == 2 and isinstance(component[0], type):
            self.cls, self.params = component[0], dict(component[1])
        elif isinstance(component, type):
            self.cls, self.params = component, {}
        elif isinstance(component, Component):
            self.cls, self.params = type(component), component.config.model_dump()
            if resources is None and getattr(component, "resources", None):
                resources = dict(component.resources)
        else:
            raise TypeError(f"expected a component class, a (class, params) pair or an instance, got {component!r}")
        self.resources = resources
        self.__name__ = self.cls.__name__
        self.name = name or self.cls.__name__
        self.built: list[Any] = []

    @property
    def required_resources(self) -> tuple[str, ...]:
        """The names of the runtime resources the class declares."""
        return tuple(getattr(self.cls, "required_resources", ()) or ())

    def missing_resources(self) -> list[str]:
        """The required resources the kit was not given."""
        required = self.required_resources
        if not required:
            return []
        given = self._given()
        return [r for r in required if r not in given]

    def _given(self) -> Mapping[str, Any]:
        given = self.resources() if callable(self.resources) else self.resources
        return given or {}

    def build(self, **extra):
        """The component built from its parameters (and ``extra``), with the resources it declares.

        Raises :class:`MissingResourceError` naming a required resource the kit was not given.
        """
        required = self.required_resources
        params = {**self.params, **extra}
        if not required:
            obj = self.cls(**params)
        else:
            given = self._given()
            missing = [r for r in required if r not in given]
            if missing:
                names = ", ".join(f"'{r}'" for r in missing)
                raise MissingResourceError(
                    f"{self.__name__} needs the runtime resource(s) {names} (required_resources = {required}), "
                    f"which the conformance kit was not given: pass resources={{{', '.join(repr(r) + ': ...' for r in missing)}}} "
                    "to check_component or parametrize_with_checks"
                )
            obj = self.cls(**params, resources={r: given[r] for r in required})
        self.built.append(obj)
        return obj

    def close_built(self) -> None:
        """Close every component built for a check (errors are check_close's to report)."""
        while self.built:
            close_quietly(self.built.pop())


def close_quietly(obj) -> None:
    close = getattr(obj, "close", None)
    if callable(close):
        try:
            close()
        except Exception:  # noqa: BLE001 - reported by check_close, not by every check
            pass


def subject(component, resources: Resources = None) -> Subject:
    if isinstance(component, Subject) and resources is None:
        return component
    return Subject(component, resources)


def build(cls, **params):
    """Build a component for a check: through its :class:`Subject`, or a bare class called directly."""
    return cls.build(**params) if isinstance(cls, Subject) else subject(cls).build(**params)


def component_class(cls) -> type:
    return cls.cls if isinstance(cls, Subject) else subject(cls).cls


def fail(cls, msg: str):
    raise AssertionError(f"{getattr(cls, '__name__', type(cls).__name__)}: {msg}")
