"""The component registry, over Python entry points.

One entry-point group per kind (``uvservo.robots``, ``uvservo.cameras``, ...).
Each entry point names a class implementing that kind's interface. Listing
names imports nothing; a class is imported only when it is asked for, and is
then checked: it must subclass the kind's interface and carry a frozen,
``extra="forbid"`` config model.

Built-in components register exactly like third-party ones, in the
``[project.entry-points]`` tables of ``pyproject.toml``.
"""

from __future__ import annotations

import difflib
import importlib.metadata as md
import inspect
from dataclasses import dataclass
from typing import Any, Callable, Iterable

from pydantic import BaseModel

from uvservo.config import ComponentConfig, validate_params
from uvservo.errors import RegistryError, UnknownComponentError
from uvservo.interfaces import INTERFACES, Component

__all__ = [
    "KINDS",
    "ENTRY_POINT_PREFIX",
    "ComponentEntry",
    "Registry",
    "default_registry",
    "make",
    "list_components",
    "load",
]

ENTRY_POINT_PREFIX = "uvservo."
KINDS: tuple[str, ...] = tuple(INTERFACES)

_KIND_LABEL = {
    "robots": "robot",
    "cameras": "camera",
    "feature_extractors": "feature extractor",
    "projective_features": "projective feature",
    "jacobian_estimators": "jacobian estimator",
    "control_laws": "control law",
}


@dataclass(frozen=True)
class ComponentEntry:
    """One registered component, not yet imported."""

    kind: str
    name: str
    value: str  # "module:Class"
    distribution: str
    loader: Callable[[], Any]

    def load(self) -> type[Component]:
        try:
            obj = self.loader()
        except Exception as err:  # any import-time failure of a plugin
            raise RegistryError(
                f"Could not load {_KIND_LABEL[self.kind]} '{self.name}' ({self.value}) "
                f"from distribution '{self.distribution}': {type(err).__name__}: {err}"
            ) from err
        check_component_class(self.kind, obj, f"'{self.name}' ({self.value}) from distribution '{self.distribution}'")
        return obj


def check_component_class(kind: str, obj: Any, where: str) -> None:
    """Reject an entry that is not a proper implementation of ``kind``'s interface."""
    interface = INTERFACES[kind]
    label = _KIND_LABEL[kind]
    if not (inspect.isclass(obj) and issubclass(obj, interface)):
        raise RegistryError(
            f"The {label} entry {where} is {obj!r}, which is not a subclass of "
            f"uvservo.interfaces.{interface.__name__}"
        )
    if inspect.isabstract(obj):
        missing = ", ".join(sorted(obj.__abstractmethods__))
        raise RegistryError(f"The {label} entry {where} does not implement: {missing}")
    cfg = getattr(obj, "Config", None)
    if not (inspect.isclass(cfg) and issubclass(cfg, BaseModel)):
        raise RegistryError(f"The {label} entry {where} has no pydantic Config model")
    mc = cfg.model_config
    if not issubclass(cfg, ComponentConfig) and (mc.get("extra") != "forbid" or not mc.get("frozen")):
        raise RegistryError(
            f"The {label} entry {where}: {cfg.__name__} must be frozen with extra='forbid' "
            f"(subclass uvservo.config.ComponentConfig)"
        )


def _entry_points_of(group: str):
    return md.entry_points(group=group)


def _distribution_name(ep) -> str:
    dist = getattr(ep, "dist", None)
    return getattr(dist, "name", None) or "<unknown distribution>"


class Registry:
    """Registered components by kind.

    Parameters
    ----------
    entry_points : callable, optional
        ``group -> iterable of importlib.metadata.EntryPoint``; the installed
        entry points by default. Tests pass their own.
    """

    def __init__(self, entry_points: Callable[[str], Iterable[Any]] | None = None):
        self._source = entry_points or _entry_points_of
        self._entries: dict[str, dict[str, ComponentEntry]] | None = None
        self._extra: dict[str, dict[str, ComponentEntry]] = {k: {} for k in KINDS}
        self._classes: dict[tuple[str, str], type[Component]] = {}

    # -- discovery (imports nothing)
    def _scan(self) -> dict[str, dict[str, ComponentEntry]]:
        if self._entries is None:
            entries: dict[str, dict[str, ComponentEntry]] = {}
            for kind in KINDS:
                found: dict[str, ComponentEntry] = {}
                for ep in self._source(ENTRY_POINT_PREFIX + kind):
                    entry = ComponentEntry(kind, ep.name, ep.value, _distribution_name(ep), ep.load)
                    prev = found.get(ep.name)
                    if prev is not None and prev.value != entry.value:
                        raise RegistryError(
                            f"The {_KIND_LABEL[kind]} name '{ep.name}' is registered twice: "
                            f"by distribution '{prev.distribution}' ({prev.value}) and by "
                            f"distribution '{entry.distribution}' ({entry.value}). Uninstall one."
                        )
                    found[ep.name] = entry
                entries[kind] = found
            self._entries = entries
        return self._entries

    def _all(self, kind: str) -> dict[str, ComponentEntry]:
        kind = _plural(kind)
        self._check_kind(kind)
        return {**self._scan()[kind], **self._extra[kind]}

    @staticmethod
    def _check_kind(kind: str) -> None:
        if kind not in KINDS:
            close = difflib.get_close_matches(kind, KINDS, n=1)
            hint = f" Did you mean '{close[0]}'?" if close else ""
            raise UnknownComponentError(f"Unknown component kind '{kind}'.{hint} Kinds: {', '.join(KINDS)}.")

    def names(self, kind: str) -> list[str]:
        """Sorted names registered for ``kind``; imports nothing."""
        return sorted(self._all(kind))

    def entries(self, kind: str) -> list[ComponentEntry]:
        """The entries of ``kind``, sorted by name; imports nothing."""
        return [e for _, e in sorted(self._all(kind).items())]

    def register(self, kind: str, name: str, cls: type[Component], distribution: str = "<runtime>") -> None:
        """Register a class in this process (for notebooks and tests).

        Installed packages register through entry points instead.
        """
        kind = _plural(kind)
        self._check_kind(kind)
        check_component_class(kind, cls, f"'{name}'")
        existing = self._all(kind).get(name)
        if existing is not None:
            raise RegistryError(
                f"The {_KIND_LABEL[kind]} name '{name}' is already registered by distribution "
                f"'{existing.distribution}' ({existing.value})"
            )
        value = f"{cls.__module__}:{cls.__qualname__}"
        self._extra[kind][name] = ComponentEntry(kind, name, value, distribution, lambda: cls)

    # -- loading
    def load(self, kind: str, name: str) -> type[Component]:
        """Import and check the class registered as ``name``."""
        kind = _plural(kind)
        key = (kind, name)
        if key not in self._classes:
            entries = self._all(kind)
            entry = entries.get(name)
            if entry is None:
                label = _KIND_LABEL[kind]
                available = sorted(entries)
                close = difflib.get_close_matches(name, available, n=1)
                hint = f" Did you mean '{close[0]}'?" if close else ""
                raise UnknownComponentError(
                    f"Unknown {label} '{name}'.{hint} Available: {', '.join(available) or '(none)'}."
                )
            self._classes[key] = entry.load()
        return self._classes[key]

    def make(self, kind: str, name: str, /, **params) -> Component:
        """Build a validated component: ``make("jacobian_estimators", "broyden", alpha=0.5)``."""
        kind = _plural(kind)
        cls = self.load(kind, name)
        config = validate_params(cls.Config, params, f"{_KIND_LABEL[kind]} '{name}'")
        return cls(config)

    def name_of(self, kind: str, cls: type) -> str | None:
        """The name ``cls`` is registered under for ``kind``, or None; imports nothing."""
        value = f"{cls.__module__}:{cls.__qualname__}"
        for name, entry in self._all(kind).items():
            if entry.value == value:
                return name
        return None

    def config_class(self, kind: str, name: str) -> type[ComponentConfig]:
        return self.load(kind, name).Config


_default: Registry | None = None


def default_registry() -> Registry:
    """The registry over the installed entry points."""
    global _default
    if _default is None:
        _default = Registry()
    return _default


def make(kind: str, name: str, /, **params) -> Component:
    """Build component ``name`` of ``kind`` with validated ``params``.

    ``kind`` is one of :data:`KINDS`; singular forms (``"robot"``,
    ``"jacobian_estimator"``) are accepted too.
    """
    return default_registry().make(_plural(kind), name, **params)


def load(kind: str, name: str) -> type[Component]:
    """The class registered as ``name`` of ``kind``."""
    return default_registry().load(_plural(kind), name)


def list_components() -> dict[str, list[ComponentEntry]]:
    """Every registered component by kind; imports nothing."""
    reg = default_registry()
    return {kind: reg.entries(kind) for kind in KINDS}


def _plural(kind: str) -> str:
    if kind in KINDS:
        return kind
    for k in KINDS:
        if k.rstrip("s") == kind or _KIND_LABEL[k].replace(" ", "_") == kind:
            return k
    return kind
