"""The bottom of the component layer: :class:`Component`, :class:`ComponentConfig` and parameter validation.

Everything a component is, apart from its kind: a frozen pydantic config
that forbids unknown keys, the runtime resources it needs beside that config
(a driver, a device handle), and ``close()``. This module imports nothing of
uvservo but :mod:`uvservo.errors`, so that the interfaces, the kinds, the
registry and the config layer all build on it without an import cycle.

Rules every config model built on :class:`ComponentConfig` follows (the
``[scenario]`` and ``[run]`` models of :mod:`uvservo.config` too):

- numbers must be finite: ``nan`` and ``inf`` are rejected for every float
  field, so a cap such as ``max_joint_speed_rad_s`` cannot be lifted by ``inf``;
  a field that may be unbounded says so by allowing ``"none"`` (below);
- ``true`` and ``false`` are accepted only where the field is a boolean: a
  number field given ``run.max_iterations = true`` is an error, not ``1``;
- ``"none"`` (any case) is the TOML and ``--set`` spelling of None, accepted
  by every field whose value may be None; a field that cannot be None takes
  ``"none"`` as a plain string.
"""

from __future__ import annotations

import difflib
import types
import typing
from abc import ABC
from typing import Any, ClassVar, Literal, Mapping

from pydantic import BaseModel, ConfigDict, ValidationError, ValidationInfo, field_validator

from uvservo.errors import ConfigError, RegistryError

__all__ = [
    "Component",
    "ComponentConfig",
    "MODEL_CONFIG",
    "check_value",
    "format_validation_error",
    "validate_params",
    "validate_component_params",
    "check_config_model",
    "check_resources",
]


#: What every config model is: frozen, unknown keys forbidden, numbers finite.
MODEL_CONFIG = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


def _admits_bool(annotation: Any) -> bool:
    """Whether a value of ``annotation`` may be (or contain) a bool."""
    if annotation is bool or annotation is Any:
        return True
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return True  # a nested model validates its own fields
    args = typing.get_args(annotation)
    if typing.get_origin(annotation) is Literal:
        return any(isinstance(a, bool) for a in args)
    return any(_admits_bool(a) for a in args if a is not Ellipsis)


def _contains_bool(value: Any) -> bool:
    if isinstance(value, bool):
        return True
    if isinstance(value, (list, tuple)):
        return any(_contains_bool(v) for v in value)
    return False


def _admits_none(annotation: Any) -> bool:
    return typing.get_origin(annotation) in (typing.Union, types.UnionType) and type(None) in typing.get_args(
        annotation
    )


def check_value(cls: type[BaseModel], value: Any, info: ValidationInfo) -> Any:
    """The rules every field follows before its own validation (see the module docstring).

    Used as ``field_validator("*", mode="before")(classmethod(check_value))``.
    """
    field = cls.model_fields.get(info.field_name or "")
    if field is None:
        return value
    annotation = field.annotation
    if isinstance(value, str) and value.strip().lower() == "none" and _admits_none(annotation):
        return None
    if _contains_bool(value) and not _admits_bool(annotation):
        raise ValueError("expected a number, not a boolean (true and false are for on/off settings)")
    return value


class ComponentConfig(BaseModel):
    """Base of every component's configuration: frozen, unknown keys forbidden.

    Numbers must be finite; booleans are accepted only by boolean fields;
    ``"none"`` sets a field that may be None to None.
    """

    model_config = MODEL_CONFIG

    _check_value = field_validator("*", mode="before")(classmethod(check_value))


# ---------------------------------------------------------------- validation


def _loc(loc) -> str:
    return ".".join(str(p) for p in loc)


def _spellings(fields) -> list[str]:
    """The names of ``fields`` and, for pydantic fields, their aliases (``lambda`` for ``gain``)."""
    out = list(fields)
    if isinstance(fields, Mapping):
        for info in fields.values():
            alias = getattr(info, "validation_alias", None)
            choices = getattr(alias, "choices", None) or [alias, getattr(info, "alias", None)]
            out += [c for c in choices if isinstance(c, str) and c not in out]
    return out


def format_validation_error(err: ValidationError, prefix: str = "", fields=None) -> str:
    """One line per problem: ``key.path: what was expected (got ...)``.

    An unknown key gets the closest of ``fields`` ("did you mean ...") and
    the list of them.
    """
    lines = []
    for e in err.errors():
        path = ".".join(p for p in (prefix, _loc(e["loc"])) if p)
        if e["type"] == "extra_forbidden":
            key = str(e["loc"][-1]) if e["loc"] else ""
            msg = f"unknown key '{key}'"
            if fields:
                close = difflib.get_close_matches(key, _spellings(fields), n=1)
                if close:
                    msg += f"; did you mean '{close[0]}'?"
                msg += f" Expected one of: {', '.join(sorted(fields))}"
        elif e["type"] == "missing":
            msg = "required key is missing"
        else:
            msg = f"{e['msg']} (got {e.get('input')!r})"
        lines.append(f"{path}: {msg}")
    return "\n".join(lines)


def validate_params(config_cls: type[BaseModel], params: dict[str, Any], where: str) -> BaseModel:
    """Build ``config_cls(**params)``; raise ConfigError naming ``where.key`` on failure."""
    try:
        return config_cls(**params)
    except ValidationError as err:
        raise ConfigError(format_validation_error(err, where, config_cls.model_fields)) from None


def validate_component_params(cls: type, params: dict[str, Any], where: str) -> BaseModel:
    """The config of component class ``cls`` built from ``params``.

    A component whose ``Config`` is the bare :class:`ComponentConfig` (it
    defines none of its own) takes no parameters. Otherwise as
    :func:`validate_params`.

    Parameters
    ----------
    cls : type
        A component class.
    params : dict
        Its parameters, by name.
    where : str
        What to name in errors: ``"jacobian estimator 'broyden'"``, or a
        config table such as ``"estimator"`` (keys are reported as
        ``where.key``).

    Raises
    ------
    ConfigError
        A parameter is unknown or invalid.
    """
    config_cls = cls.Config
    if config_cls is ComponentConfig and params:
        raise ConfigError(
            f"{where} takes no parameters (it defines no Config); got: {', '.join(map(str, params))}"
        )
    return validate_params(config_cls, params, where)


def check_config_model(cfg: Any, where: str) -> None:
    """Raise unless ``cfg`` is a frozen pydantic model forbidding unknown keys.

    Any such model is a valid component ``Config``; subclassing
    :class:`ComponentConfig` is the short way to get one.

    Parameters
    ----------
    cfg : Any
        The candidate config class.
    where : str
        What owns it, named first in the message: ``"The camera 'pinhole'
        (mod:PinholeCamera) from distribution 'uvservo'"``.

    Raises
    ------
    RegistryError
        The message names ``where``, the class and every problem found.
    """
    if not (isinstance(cfg, type) and issubclass(cfg, BaseModel)):
        raise RegistryError(
            f"{where}: its Config is {cfg!r}, which is not a pydantic BaseModel subclass. "
            f"Subclass uvservo.config.ComponentConfig."
        )
    mc = cfg.model_config
    problems = []
    if not mc.get("frozen"):
        problems.append("is not frozen")
    extra = mc.get("extra")
    if extra != "forbid":
        # pydantic's default, None, ignores unknown keys
        problems.append(f"has extra={extra or 'ignore'!r}, expected extra='forbid'")
    if problems:
        raise RegistryError(
            f"{where}: its Config {cfg.__module__}.{cfg.__qualname__} {' and '.join(problems)}. "
            f"Set model_config = ConfigDict(frozen=True, extra='forbid'), or subclass "
            f"uvservo.config.ComponentConfig without changing its model_config."
        )


def check_resources(cls: type, resources: Mapping[str, Any] | None, where: str, how: str) -> dict[str, Any] | None:
    """The resources to build component class ``cls`` with: a dict, or None when it declares none.

    Parameters
    ----------
    cls : type
        A component class; ``cls.required_resources`` names what it needs.
    resources : mapping or None
        What the caller passes, by name.
    where : str
        How to name the component: ``"robot 'ur5'"``.
    how : str
        How a caller passes a resource, for the message:
        ``"make('robots', 'ur5', resources={'driver': ...})"``.

    Raises
    ------
    RegistryError
        A required resource is missing, ``resources`` is not a mapping with
        string keys, or resources are given to a component that declares none.
    """
    required = tuple(getattr(cls, "required_resources", ()) or ())
    if resources is not None and not (
        isinstance(resources, Mapping) and all(isinstance(k, str) for k in resources)
    ):
        raise RegistryError(
            f"The resources of the {where} must be a mapping of names to objects, got {type(resources).__name__}"
        )
    if not required:
        if resources:
            raise RegistryError(
                f"The {where} takes no resources (its class declares no required_resources); "
                f"got: {', '.join(sorted(resources))}"
            )
        return None
    given = dict(resources or {})
    missing = [r for r in required if r not in given]
    if missing:
        names = ", ".join(f"'{r}'" for r in missing)
        noun = "resource" if len(missing) == 1 else "resources"
        raise RegistryError(
            f"The {where} needs the runtime {noun} {names}, which {'is' if len(missing) == 1 else 'are'} not "
            f"config (it needs: {', '.join(required)}). Pass {'it' if len(missing) == 1 else 'them'} as {how}."
        )
    return given


# ---------------------------------------------------------------- the component


class Component(ABC):
    """A configurable, swappable part of a pipeline.

    Parameters
    ----------
    config : Config, optional
        The component's validated config; the default config when omitted.
    resources : dict, optional
        Runtime objects that are not config, by name (a driver, a device
        handle): required when the class declares :attr:`required_resources`,
        refused otherwise. Kept as ``self.resources``.
    **params
        Alternatively, the config's fields as keywords.
    """

    #: the component's pydantic config model (frozen, extra="forbid")
    Config: ClassVar[type[ComponentConfig]] = ComponentConfig

    #: names of the runtime resources the component needs besides its config (a driver, a device handle);
    #: ``make(kind, name, resources={...})`` passes them to the constructor as the keyword ``resources``
    required_resources: ClassVar[tuple[str, ...]] = ()

    def __init__(self, config: ComponentConfig | None = None, *, resources: Mapping[str, Any] | None = None, **params):
        if config is not None and params:
            raise ConfigError(f"{type(self).__name__}: pass either a config or keyword parameters, not both")
        if config is None:
            config = validate_component_params(type(self), params, type(self).__name__)
        elif not isinstance(config, self.Config):
            raise ConfigError(
                f"{type(self).__name__} expects a {self.Config.__name__}, got {type(config).__name__}"
            )
        self.config = config
        name = type(self).__name__
        self.resources: dict[str, Any] = (
            check_resources(type(self), resources, f"component {name}", f"{name}(..., resources={{...}})") or {}
        )

    def close(self) -> None:
        """Release what the component holds: devices, connections, files, threads.

        The pipeline calls it on every exit path of a run (converged, failed,
        interrupted), and may call it more than once, so it must be safe to
        repeat. The default does nothing.
        """

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v!r}" for k, v in self.config.model_dump().items())
        return f"{type(self).__name__}({fields})"
