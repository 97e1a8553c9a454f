"""The component registry, over Python entry points.

One entry-point group per kind (``uvservo.robots``, ``uvservo.cameras``, ...;
see :mod:`uvservo.kinds`). Each entry point names a class implementing that
kind's interface. Listing names imports nothing; a class is imported only when
it is asked for, and is then checked:

- it subclasses the kind's interface and implements every abstract member;
- every public method or property of the interface it overrides keeps the
  interface's shape: a property stays a property, and a method takes the
  interface's arguments by the same names in the same places (further
  arguments need defaults);
- its ``Config`` is a frozen pydantic model with ``extra="forbid"``;
- its ``required_resources`` is a tuple of names, and a class that declares
  any takes them as the keyword ``resources`` of its constructor.

Components get two things when built: their validated config and, when they
declare ``required_resources``, the runtime objects that are not config (a
driver, a device handle) as ``make(kind, name, resources={...})``. A
component releases them in ``close()``.

A name registered by two distributions fails when that name is loaded; the
other names still load.

Built-in components register exactly like third-party ones, in the
``[project.entry-points]`` tables of ``pyproject.toml``.
"""

from __future__ import annotations

import difflib
import functools
import importlib.metadata as md
import inspect
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping

from uvservo.component import (
    Component,
    ComponentConfig,
    check_config_model,
    check_resources,
    validate_component_params,
)
from uvservo.errors import RegistryError, UnknownComponentError
from uvservo.kinds import ENTRY_POINT_PREFIX, KINDS, Kind, kind_of

__all__ = [
    "ENTRY_POINT_PREFIX",
    "ComponentEntry",
    "Registry",
    "check_component_class",
    "default_registry",
    "make",
    "list_components",
    "load",
]

@dataclass(frozen=True)
class ComponentEntry:
    """One registered component, not yet imported.

    ``conflict`` is set when other distributions register the same name
    under other values: loading the entry then raises it.
    """

    kind: str
    name: str
    value: str  # "module:Class"
    distribution: str
    loader: Callable[[], Any]
    conflict: str | None = None

    @property
    def where(self) -> str:
        return f"'{self.name}' ({self.value}) from distribution '{self.distribution}'"

    def load(self) -> type[Component]:
        if self.conflict is not None:
            raise RegistryError(self.conflict)
        try:
            obj = self.loader()
        except Exception as err:  # any import-time failure of a plugin
            raise RegistryError(
                f"Could not load {kind_of(self.kind).label} {self.where}: {type(err).__name__}: {err}"
            ) from err
        check_component_class(self.kind, obj, self.where)
        return obj


# ---------------------------------------------------------------- checks


def check_component_class(kind: str | Kind, obj: Any, where: str) -> None:
    """Reject ``obj`` unless it is a proper implementation of ``kind``'s interface.

    Parameters
    ----------
    kind : str or Kind
        Any spelling :func:`uvservo.kinds.kind_of` accepts.
    obj : Any
        The candidate class.
    where : str
        How to name it: ``"'broyden' (mod:Cls) from distribution 'uvservo'"``.

    Raises
    ------
    RegistryError
        Not a subclass of the interface, abstract, a method or property
        whose shape differs from the interface's, or a bad ``Config``.
    """
    k = kind_of(kind)
    interface = k.interface
    if not (inspect.isclass(obj) and issubclass(obj, interface)):
        raise RegistryError(
            f"The {k.label} {where} is {obj!r}, which is not a subclass of "
            f"uvservo.interfaces.{interface.__name__}"
        )
    if inspect.isabstract(obj):
        missing = ", ".join(sorted(obj.__abstractmethods__))
        raise RegistryError(f"The {k.label} {where} does not implement: {missing}")
    problems = _member_mismatches(interface, obj)
    if len(problems) == 1:
        raise RegistryError(f"The {k.label} {where}: {problems[0]}")
    if problems:
        raise RegistryError(f"The {k.label} {where} does not match its interface:\n  " + "\n  ".join(problems))
    check_config_model(getattr(obj, "Config", None), f"The {k.label} {where}")
    _check_resource_declaration(obj, f"The {k.label} {where}")


def _check_resource_declaration(cls: type, where: str) -> None:
    """A class's ``required_resources``: a tuple of names, taken by its constructor as ``resources``."""
    required = getattr(cls, "required_resources", ())
    if not (isinstance(required, tuple) and all(isinstance(r, str) and r for r in required)):
        raise RegistryError(
            f"{where}: required_resources must be a tuple of resource names such as ('driver',), got {required!r}"
        )
    if not required:
        return
    sig = _signature(cls.__init__)
    if sig is None:
        return
    params = sig.parameters.values()
    if not any(p.kind is _P.VAR_KEYWORD for p in params) and not any(
        p.name == "resources" and p.kind is not _P.POSITIONAL_ONLY for p in params
    ):
        raise RegistryError(
            f"{where} declares required_resources {required}, but its __init__{sig} takes no keyword "
            f"'resources': add 'resources' (a dict of them by name) and pass it on to Component.__init__"
        )


_PROPERTIES = (property, functools.cached_property)
_P = inspect.Parameter
_POSITIONAL = (_P.POSITIONAL_ONLY, _P.POSITIONAL_OR_KEYWORD)


def _interface_members(interface: type) -> dict[str, tuple[type, Any]]:
    """Public methods and properties of ``interface`` and its Component bases.

    Read from the class at call time, so the check follows the interfaces
    as they are: ``name -> (defining class, attribute as stored)``.
    """
    out: dict[str, tuple[type, Any]] = {}
    for base in reversed(interface.__mro__):
        if not (isinstance(base, type) and issubclass(base, Component)):
            continue
        for name, attr in vars(base).items():
            if name.startswith("_"):
                continue
            if isinstance(attr, (*_PROPERTIES, staticmethod, classmethod)) or inspect.isfunction(attr):
                out[name] = (base, attr)
    return out


def _own_attribute(cls: type, name: str) -> tuple[type, Any] | None:
    for klass in cls.__mro__:
        if name in vars(klass):
            return klass, vars(klass)[name]
    return None


def _function_of(attr: Any) -> tuple[Callable, bool] | None:
    """``(function, takes self or cls first)`` of a stored method, or None."""
    if isinstance(attr, staticmethod):
        return attr.__func__, False
    if isinstance(attr, classmethod):
        return attr.__func__, True
    if inspect.isfunction(attr):
        return attr, True
    return None


def _signature(func: Callable) -> inspect.Signature | None:
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):  # builtins and extension types may have none
        return None
    return sig.replace(
        parameters=[p.replace(annotation=_P.empty) for p in sig.parameters.values()],
        return_annotation=inspect.Signature.empty,
    )


def _member_mismatches(interface: type, cls: type) -> list[str]:
    problems = []
    for name, (owner, expected) in _interface_members(interface).items():
        found = _own_attribute(cls, name)
        if found is None or found[0] in interface.__mro__:
            continue  # inherited from the interface, not overridden
        got = found[1]
        problem = _mismatch(name, owner.__name__, expected, got)
        if problem:
            problems.append(problem)
    return problems


def _describe(attr: Any) -> str:
    if isinstance(attr, _PROPERTIES):
        return "a property"
    if _function_of(attr) is not None or callable(attr):
        return "a method"
    return f"the {type(attr).__name__} {attr!r}"


def _mismatch(name: str, owner: str, expected: Any, got: Any) -> str | None:
    """What is wrong with ``got`` overriding ``owner.name`` (``expected``), or None."""
    qualname = f"{owner}.{name}"
    if isinstance(expected, _PROPERTIES):
        if isinstance(got, _PROPERTIES):
            return None
        return f"{name} is {_describe(got)}, but {qualname} is a property (decorate it with @property)"
    if isinstance(got, _PROPERTIES) or _function_of(got) is None:
        if not isinstance(got, _PROPERTIES) and callable(got):
            return None  # a callable object we cannot take apart; let it be
        return f"{name} is {_describe(got)}, but {qualname} is a method"
    exp_func, exp_bound = _function_of(expected)
    got_func, got_bound = _function_of(got)
    exp_sig, got_sig = _signature(exp_func), _signature(got_func)
    if exp_sig is None or got_sig is None:
        return None
    exp_params = list(exp_sig.parameters.values())[1 if exp_bound else 0 :]
    got_params = list(got_sig.parameters.values())
    if got_bound:
        if not got_params:
            return f"{name}{got_sig} does not match {qualname}{exp_sig}: it takes no 'self'"
        if got_params[0].kind in _POSITIONAL:
            got_params = got_params[1:]
    problem = _parameter_mismatch(exp_params, got_params)
    if problem is None:
        return None
    return f"{name}{got_sig} does not match {qualname}{exp_sig}: {problem}"


def _parameter_mismatch(expected: list[inspect.Parameter], got: list[inspect.Parameter]) -> str | None:
    """What keeps ``got`` (self dropped) from taking every call ``expected`` takes."""
    got_pos = [p for p in got if p.kind in _POSITIONAL]
    got_by_name = {p.name: p for p in got if p.kind is not _P.POSITIONAL_ONLY}
    var_pos = any(p.kind is _P.VAR_POSITIONAL for p in got)
    var_kw = any(p.kind is _P.VAR_KEYWORD for p in got)
    exp_pos = [p for p in expected if p.kind in _POSITIONAL]
    matched: set[str] = set()

    for i, e in enumerate(exp_pos):
        if i >= len(got_pos):
            # the loop passes these by position: *args covers them, **kwargs does not
            if var_pos:
                continue
            if e.name in got_by_name and got_by_name[e.name].kind is _P.KEYWORD_ONLY:
                return f"argument '{e.name}' is keyword-only, but is passed by position"
            return f"missing argument '{e.name}'"
        g = got_pos[i]
        matched.add(g.name)
        if e.kind is _P.POSITIONAL_OR_KEYWORD:
            if g.name != e.name:
                if any(p.name == e.name for p in got):
                    return f"'{g.name}' stands where argument '{e.name}' is expected"
                return f"missing argument '{e.name}' ('{g.name}' stands in its place)"
            if g.kind is _P.POSITIONAL_ONLY:
                return f"argument '{e.name}' is positional-only, but may be passed by name"
        if e.default is not _P.empty and g.default is _P.empty:
            return f"argument '{g.name}' has no default, but callers may omit it (default {e.default!r})"

    for e in expected:
        if e.kind is _P.KEYWORD_ONLY:
            g = got_by_name.get(e.name)
            if g is None:
                if var_kw:
                    continue
                return f"missing argument '{e.name}'"
            matched.add(g.name)
            if e.default is not _P.empty and g.default is _P.empty:
                return f"argument '{g.name}' has no default, but callers may omit it (default {e.default!r})"
        elif e.kind is _P.VAR_POSITIONAL and not var_pos:
            return f"missing *{e.name}"
        elif e.kind is _P.VAR_KEYWORD and not var_kw:
            return f"missing **{e.name}"

    for g in got:
        if g.name in matched or g.kind in (_P.VAR_POSITIONAL, _P.VAR_KEYWORD):
            continue
        if g.default is _P.empty:
            return f"extra argument '{g.name}' has no default"
    return None


# ---------------------------------------------------------------- registry


def _entry_points_of(group: str):
    return md.entry_points(group=group)


def _distribution_name(ep) -> str:
    dist = getattr(ep, "dist", None)
    return getattr(dist, "name", None) or "<unknown distribution>"


def _conflict_message(k: Kind, name: str, entries: list[ComponentEntry]) -> str:
    by = [f"by distribution '{e.distribution}' ({e.value})" for e in entries]
    times = "twice" if len(by) == 2 else f"{len(by)} times"
    return (
        f"The {k.label} name '{name}' is registered {times}: {', '.join(by[:-1])} and {by[-1]}. "
        f"Uninstall all but one."
    )


class Registry:
    """Registered components by kind.

    Every method taking a ``kind`` accepts any spelling
    :func:`uvservo.kinds.kind_of` does: ``"jacobian_estimators"``,
    ``"jacobian_estimator"``, ``"estimator"``, ``"jacobian estimator"``, ...

    Parameters
    ----------
    entry_points : callable, optional
        ``group -> iterable of importlib.metadata.EntryPoint``; the installed
        entry points by default. Tests pass their own.
    """

    def __init__(self, entry_points: Callable[[str], Iterable[Any]] | None = None):
        self._source = entry_points or _entry_points_of
        self._entries: dict[str, dict[str, list[ComponentEntry]]] | None = None
        self._extra: dict[str, dict[str, ComponentEntry]] = {k.kind: {} for k in KINDS}
        self._classes: dict[tuple[str, str], type[Component]] = {}

    # -- discovery (imports nothing)
    def _scan(self) -> dict[str, dict[str, list[ComponentEntry]]]:
        if self._entries is None:
            entries: dict[str, dict[str, list[ComponentEntry]]] = {}
            for k in KINDS:
                found: dict[str, list[ComponentEntry]] = {}
                for ep in self._source(k.group):
                    same = found.setdefault(ep.name, [])
                    if any(e.value == ep.value for e in same):
                        continue  # one distribution seen twice on the path
                    same.append(ComponentEntry(k.kind, ep.name, ep.value, _distribution_name(ep), ep.load))
                for name, same in found.items():
                    if len(same) > 1:
                        conflict = _conflict_message(k, name, same)
                        found[name] = [
                            ComponentEntry(e.kind, e.name, e.value, e.distribution, e.loader, conflict) for e in same
                        ]
                entries[k.kind] = found
            self._entries = entries
        return self._entries

    def _all(self, kind: Kind) -> dict[str, list[ComponentEntry]]:
        return {**self._scan()[kind.kind], **{n: [e] for n, e in self._extra[kind.kind].items()}}

    def names(self, kind: str) -> list[str]:
        """Sorted names registered for ``kind``; imports nothing."""
        return sorted(self._all(kind_of(kind)))

    def entries(self, kind: str) -> list[ComponentEntry]:
        """The entries of ``kind``, sorted by name; imports nothing.

        A name registered by several distributions has one entry for each.
        """
        return [e for _, same in sorted(self._all(kind_of(kind)).items()) for e in same]

    def register(self, kind: str, name: str, cls: type[Component], distribution: str = "<runtime>") -> None:
        """Register a class in this process (for notebooks and tests).

        Installed packages register through entry points instead. The class
        goes through the same checks as an entry point's.
        """
        k = kind_of(kind)
        value = f"{cls.__module__}:{cls.__qualname__}" if inspect.isclass(cls) else repr(cls)
        check_component_class(k, cls, f"'{name}' ({value})")
        existing = self._all(k).get(name)
        if existing:
            raise RegistryError(
                f"The {k.label} name '{name}' is already registered by distribution "
                f"'{existing[0].distribution}' ({existing[0].value})"
            )
        self._extra[k.kind][name] = ComponentEntry(k.kind, name, value, distribution, lambda: cls)

    # -- loading
    def load(self, kind: str, name: str) -> type[Component]:
        """Import and check the class registered as ``name``.

        Raises
        ------
        UnknownComponentError
            No such kind or name; the message suggests the closest.
        RegistryError
            The class cannot be imported, fails a check, or the name is
            registered by several distributions.
        """
        k = kind_of(kind)
        key = (k.kind, name)
        if key not in self._classes:
            entries = self._all(k)
            same = entries.get(name)
            if not same:
                available = sorted(entries)
                close = difflib.get_close_matches(name, available, n=1)
                hint = f" Did you mean '{close[0]}'?" if close else ""
                raise UnknownComponentError(
                    f"Unknown {k.label} '{name}'.{hint} Available: {', '.join(available) or '(none)'}."
                )
            self._classes[key] = same[0].load()
        return self._classes[key]

    def make(self, kind: str, name: str, /, *, resources: Mapping[str, Any] | None = None, **params) -> Component:
        """Build a validated component: ``make("jacobian_estimators", "broyden", alpha=0.5)``.

        Parameters
        ----------
        kind, name : str
            The kind (any spelling :func:`uvservo.kinds.kind_of` accepts) and
            the registered name.
        resources : dict, optional
            Runtime objects that are not config, by name (a driver, a device
            handle), for a component whose class declares
            ``required_resources``; passed to its constructor as the keyword
            ``resources``. A component that declares none is built from its
            config alone, and refuses resources.
        **params
            The component's config fields.

        Raises
        ------
        ConfigError
            A parameter is unknown or invalid, or the component takes none.
        RegistryError
            A required resource is missing (the message names it, the
            component and how to pass it), or resources are given to a
            component that takes none.
        """
        k = kind_of(kind)
        cls = self.load(k, name)
        where = f"{k.label} '{name}'"
        config = validate_component_params(cls, params, where)
        given = check_resources(
            cls, resources, where, f"make({k.kind!r}, {name!r}, resources={{'<name>': <object>, ...}})"
        )
        if given is None:
            return cls(config)
        return cls(config, resources=given)

    def name_of(self, kind: str, cls: type) -> str | None:
        """The name ``cls`` is registered under for ``kind``, or None; imports nothing."""
        value = f"{cls.__module__}:{cls.__qualname__}"
        for name, same in self._all(kind_of(kind)).items():
            if any(e.value == value for e in same):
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


def make(kind: str, name: str, /, *, resources: Mapping[str, Any] | None = None, **params) -> Component:
    """Build component ``name`` of ``kind`` with validated ``params``.

    ``kind`` is any spelling :func:`uvservo.kinds.kind_of` accepts: a registry
    key of :data:`uvservo.kinds.KINDS` (``"robots"``), its singular
    (``"robot"``, ``"jacobian_estimator"``), its config table
    (``"estimator"``) or label (``"jacobian estimator"``). ``resources``
    holds the runtime objects a component declares in its
    ``required_resources`` (see :meth:`Registry.make`).
    """
    return default_registry().make(kind, name, resources=resources, **params)


def load(kind: str, name: str) -> type[Component]:
    """The class registered as ``name`` of ``kind`` (any spelling)."""
    return default_registry().load(kind, name)


def list_components() -> dict[str, list[ComponentEntry]]:
    """Every registered component by kind key; imports nothing."""
    reg = default_registry()
    return {k.kind: reg.entries(k.kind) for k in KINDS}
