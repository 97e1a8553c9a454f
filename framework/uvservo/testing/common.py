"""Checks every component passes, of any kind: interface, config, construction, close()."""

from __future__ import annotations

from uvservo.config import check_config_model as _check_config_model
from uvservo.config import validate_component_params
from uvservo.errors import ConfigError, RegistryError
from uvservo.registry import check_component_class

from ._subject import Subject
from ._subject import build as _build
from ._subject import component_class as _class
from ._subject import fail as _fail

__all__ = [
    "check_interface",
    "check_config_model",
    "check_default_construction",
    "check_unknown_parameter_rejected",
    "check_close",
]


def check_interface(kind: str, cls) -> None:
    """The class implements the kind's interface completely, with the interface's signatures, and a valid Config.

    The same checks the registry applies when it loads a plugin.
    """
    try:
        check_component_class(kind, _class(cls), f"'{cls.__name__}'")
    except RegistryError as err:
        _fail(cls, str(err))


def check_config_model(kind: str, cls) -> None:
    """``Config`` is a frozen pydantic model that forbids unknown keys."""
    try:
        _check_config_model(getattr(_class(cls), "Config", None), cls.__name__)
    except RegistryError as err:
        _fail(cls, str(err))


def check_default_construction(kind: str, cls) -> None:
    """The component builds from its default config and keeps it."""
    obj = _build(cls)
    Config = _class(cls).Config
    if not isinstance(getattr(obj, "config", None), Config):
        _fail(cls, "does not keep its validated config as .config")
    params = cls.params if isinstance(cls, Subject) else {}
    if obj.config != validate_component_params(_class(cls), params, cls.__name__):
        _fail(cls, "changed its config while constructing")


def check_unknown_parameter_rejected(kind: str, cls) -> None:
    """A misspelt parameter is an error that names it."""
    try:
        _build(cls, no_such_parameter_xyz=1)
    except ConfigError as err:
        if "no_such_parameter_xyz" not in str(err):
            _fail(cls, f"the error for an unknown parameter does not name it: {err}")
        return
    _fail(cls, "accepted an unknown parameter 'no_such_parameter_xyz'")


def check_close(kind: str, cls) -> None:
    """``close()`` releases the component and may be called twice (the pipeline calls it on every exit path)."""
    obj = _build(cls)
    close = getattr(obj, "close", None)
    if not callable(close):
        _fail(cls, "has no close() method (Component.close releases what a component holds)")
    for attempt in ("first", "second"):
        try:
            close()
        except Exception as err:  # noqa: BLE001 - any error is the finding
            _fail(cls, f"the {attempt} call of close() raised {type(err).__name__}: {err}")
