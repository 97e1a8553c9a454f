"""Checks the registry runs on a plugin class when it is loaded.

Fake plugins are built from the interfaces as they are (every abstract member
implemented with the interface's own signature), then one member is spoilt.
"""

import abc
import functools
import inspect
import sys
import types

import pytest
from pydantic import BaseModel, ConfigDict

from uvservo.component import Component
from uvservo.config import ComponentConfig, check_config_model, validate_component_params
from uvservo.errors import ConfigError, RegistryError, UnknownComponentError
from uvservo.interfaces import ControlLaw, JacobianEstimator, ProjectiveFeature, Robot
from uvservo.kinds import KINDS, TABLES, Kind, kind_of
from uvservo.registry import Registry

from helpers import entry_point

MODULE = "uvservo_fake_checks_mod"


_ep = entry_point


def _implement(interface, name="Fake", **members):
    """A concrete subclass of ``interface`` with ``members`` replacing the stubs."""
    ns = {}
    for attr in interface.__abstractmethods__:
        stored = inspect.getattr_static(interface, attr)
        if isinstance(stored, property):
            ns[attr] = property(lambda self: None)
        else:

            @functools.wraps(stored)  # keeps the interface's signature
            def stub(*args, **kwargs):
                return None

            stub.__isabstractmethod__ = False
            ns[attr] = stub
    ns.update(members)
    ns["__module__"] = MODULE
    ns["__qualname__"] = name
    return type(name, (interface,), ns)


@pytest.fixture
def plugins(monkeypatch):
    """``plugins(kind, name=cls, ...)``: a Registry over fake entry points of distribution 'pkg'."""
    mod = types.ModuleType(MODULE)
    monkeypatch.setitem(sys.modules, MODULE, mod)

    def build(kind, **classes):
        eps = []
        for name, cls in classes.items():
            setattr(mod, cls.__name__, cls)
            eps.append(_ep(name, f"{MODULE}:{cls.__name__}", kind_of(kind).group, "pkg"))
        return Registry(entry_points=lambda group: [ep for ep in eps if ep.group == group])

    return build


def _refusal(plugins, kind, cls, name="foo"):
    reg = plugins(kind, **{name: cls})
    with pytest.raises(RegistryError) as info:
        reg.load(kind, name)
    return str(info.value)


# ---------------------------------------------------------------- signatures


def test_the_stubs_pass_every_check(plugins):
    # the baseline every refusal below spoils one member of
    for k in KINDS:
        reg = plugins(k.kind, foo=_implement(k.interface, "Foo"))
        assert issubclass(reg.load(k.kind, "foo"), k.interface)


def test_missing_argument_is_named_with_both_signatures(plugins):
    def update(self, q):
        pass

    msg = _refusal(plugins, "jacobian_estimators", _implement(JacobianEstimator, "Foo", update=update))
    assert msg == (
        f"The jacobian estimator 'foo' ({MODULE}:Foo) from distribution 'pkg': "
        "update(self, q) does not match JacobianEstimator.update(self, q, s): missing argument 's'"
    )


@pytest.mark.parametrize(
    "source, problem",
    [
        ("def update(self, q, features): pass", "missing argument 's' ('features' stands in its place)"),
        ("def update(self, s, q): pass", "'s' stands where argument 'q' is expected"),
        ("def update(self, q, s, weight): pass", "extra argument 'weight' has no default"),
        ("def update(self, q, *, s): pass", "argument 's' is keyword-only, but is passed by position"),
        ("def update(self, q, s, /): pass", "argument 'q' is positional-only, but may be passed by name"),
        ("def update(self, q, **kwargs): pass", "missing argument 's'"),
    ],
)
def test_method_signature_mismatch_is_refused(plugins, source, problem):
    ns = {}
    exec(source, ns)
    msg = _refusal(plugins, "jacobian_estimators", _implement(JacobianEstimator, "Foo", update=ns["update"]))
    assert "does not match JacobianEstimator.update(self, q, s)" in msg
    assert msg.endswith(problem)


@pytest.mark.parametrize(
    "source",
    [
        "def update(self, q, s): pass",
        "def update(this, q, s): pass",
        "def update(self, q, s, weight=1.0): pass",
        "def update(self, q, s, *, weight=1.0): pass",
        "def update(self, *args, **kwargs): pass",
        "def update(self, q, *rest): pass",
    ],
)
def test_compatible_signatures_are_accepted(plugins, source):
    ns = {}
    exec(source, ns)
    reg = plugins("jacobian_estimators", foo=_implement(JacobianEstimator, "Foo", update=ns["update"]))
    assert reg.load("jacobian_estimators", "foo").update is ns["update"]


def test_a_default_the_interface_has_must_be_kept(plugins):
    def start(self, initial, desired, auxiliary):
        pass

    msg = _refusal(plugins, "projective_features", _implement(ProjectiveFeature, "Foo", start=start))
    assert "start(self, initial, desired, auxiliary) does not match ProjectiveFeature.start(" in msg
    assert msg.endswith("argument 'auxiliary' has no default, but callers may omit it (default ())")


def test_an_overridden_concrete_method_is_checked_too(plugins):
    def reset(self, n_joints):
        pass

    msg = _refusal(plugins, "control_laws", _implement(ControlLaw, "Foo", reset=reset))
    assert msg.endswith("reset(self, n_joints) does not match ControlLaw.reset(self): extra argument 'n_joints' has no default")


def test_a_property_replaced_by_a_method_is_refused(plugins):
    def n_joints(self):
        return 6

    msg = _refusal(plugins, "robots", _implement(Robot, "Foo", n_joints=n_joints))
    assert msg == (
        f"The robot 'foo' ({MODULE}:Foo) from distribution 'pkg': "
        "n_joints is a method, but Robot.n_joints is a property (decorate it with @property)"
    )


def test_a_property_replaced_by_a_constant_is_refused(plugins):
    msg = _refusal(plugins, "robots", _implement(Robot, "Foo", n_joints=6))
    assert msg.endswith("n_joints is the int 6, but Robot.n_joints is a property (decorate it with @property)")


def test_a_method_replaced_by_a_property_is_refused(plugins):
    msg = _refusal(
        plugins, "jacobian_estimators", _implement(JacobianEstimator, "Foo", jacobian=property(lambda self: None))
    )
    assert msg.endswith("jacobian is a property, but JacobianEstimator.jacobian is a method")


def test_several_mismatches_are_all_named(plugins):
    def update(self, q):
        pass

    def jacobian(self):
        pass

    msg = _refusal(plugins, "jacobian_estimators", _implement(JacobianEstimator, "Foo", update=update, jacobian=jacobian))
    assert "does not match its interface" in msg
    assert "missing argument 's'" in msg and "missing argument 'q'" in msg


def test_runtime_registration_checks_signatures():
    def update(self, q):
        pass

    with pytest.raises(RegistryError, match=r"update\(self, q\) does not match .*missing argument 's'"):
        Registry(entry_points=lambda group: []).register(
            "jacobian_estimators", "foo", _implement(JacobianEstimator, "Foo", update=update)
        )


# ---------------------------------------------------------------- config models


class _Loose(BaseModel):
    model_config = ConfigDict(extra="forbid")


class _Allowing(ComponentConfig):
    model_config = ConfigDict(frozen=True, extra="allow")


class _Ignoring(BaseModel):
    model_config = ConfigDict(frozen=True)


class _Plain(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    gain: float = 1.0


@pytest.mark.parametrize(
    "config, problem",
    [
        (_Loose, f"its Config {__name__}._Loose is not frozen."),
        (_Allowing, f"its Config {__name__}._Allowing has extra='allow', expected extra='forbid'."),
        (_Ignoring, f"its Config {__name__}._Ignoring has extra='ignore', expected extra='forbid'."),
        (dict, "its Config is <class 'dict'>, which is not a pydantic BaseModel subclass"),
    ],
)
def test_a_config_that_is_not_frozen_and_forbidding_is_refused(plugins, config, problem):
    msg = _refusal(plugins, "control_laws", _implement(ControlLaw, "Foo", Config=config))
    assert msg.startswith(f"The control law 'foo' ({MODULE}:Foo) from distribution 'pkg': ")
    assert problem in msg


def test_any_frozen_forbidding_pydantic_model_is_a_config(plugins):
    reg = plugins("control_laws", foo=_implement(ControlLaw, "Foo", Config=_Plain))
    assert reg.make("control_laws", "foo", gain=2.0).config == _Plain(gain=2.0)


def test_check_config_model_names_where_and_every_problem():
    class Both(BaseModel):
        model_config = ConfigDict(extra="allow")

    with pytest.raises(RegistryError) as info:
        check_config_model(Both, "FooControlLaw")
    msg = str(info.value)
    assert msg.startswith("FooControlLaw: its Config ")
    assert "Both is not frozen and has extra='allow', expected extra='forbid'" in msg
    check_config_model(_Plain, "FooControlLaw")
    check_config_model(ComponentConfig, "FooControlLaw")


# ---------------------------------------------------------------- components without a Config


def test_a_component_without_config_refuses_parameters(plugins):
    reg = plugins("control_laws", bare=_implement(ControlLaw, "Bare"))
    with pytest.raises(ConfigError) as info:
        reg.make("control_laws", "bare", gain=0.3, limit=1)
    assert str(info.value) == "control law 'bare' takes no parameters (it defines no Config); got: gain, limit"


def test_a_component_without_config_builds_without_parameters(plugins):
    reg = plugins("control_laws", bare=_implement(ControlLaw, "Bare"))
    law = reg.make("control", "bare")
    assert isinstance(law, ControlLaw) and type(law.config) is ComponentConfig


def test_validate_component_params():
    bare = _implement(ControlLaw, "Bare")
    with pytest.raises(ConfigError, match=r"^control takes no parameters \(it defines no Config\); got: gain$"):
        validate_component_params(bare, {"gain": 1}, "control")
    assert validate_component_params(bare, {}, "control") == ComponentConfig()
    tuned = _implement(ControlLaw, "Tuned", Config=_Plain)
    assert validate_component_params(tuned, {"gain": 3}, "control").gain == 3
    with pytest.raises(ConfigError, match="control.gian: unknown key 'gian'; did you mean 'gain'"):
        validate_component_params(tuned, {"gian": 3}, "control")


# ---------------------------------------------------------------- duplicates


def test_a_duplicate_name_fails_only_that_name(monkeypatch):
    mod = types.ModuleType(MODULE)
    mod.Est = _implement(JacobianEstimator, "Est")
    mod.Other = _implement(JacobianEstimator, "Other")
    mod.Law = _implement(ControlLaw, "Law")
    monkeypatch.setitem(sys.modules, MODULE, mod)
    eps = [
        _ep("dup", f"{MODULE}:Est", "uvservo.jacobian_estimators", "dist-a"),
        _ep("dup", f"{MODULE}:Other", "uvservo.jacobian_estimators", "dist-b"),
        _ep("solo", f"{MODULE}:Est", "uvservo.jacobian_estimators", "dist-a"),
        _ep("law", f"{MODULE}:Law", "uvservo.control_laws", "dist-b"),
    ]
    reg = Registry(entry_points=lambda group: [ep for ep in eps if ep.group == group])
    assert reg.names("jacobian_estimators") == ["dup", "solo"]
    assert [(e.name, e.distribution) for e in reg.entries("jacobian_estimators")] == [
        ("dup", "dist-a"),
        ("dup", "dist-b"),
        ("solo", "dist-a"),
    ]
    assert reg.load("jacobian_estimators", "solo") is mod.Est
    assert reg.load("control_laws", "law") is mod.Law
    for attempt in (lambda: reg.load("jacobian_estimators", "dup"), lambda: reg.make("estimator", "dup")):
        with pytest.raises(RegistryError) as info:
            attempt()
        assert str(info.value) == (
            f"The jacobian estimator name 'dup' is registered twice: by distribution 'dist-a' ({MODULE}:Est) "
            f"and by distribution 'dist-b' ({MODULE}:Other). Uninstall all but one."
        )
    for entry in reg.entries("jacobian_estimators"):
        if entry.name == "dup":
            with pytest.raises(RegistryError, match="registered twice"):
                entry.load()


# ---------------------------------------------------------------- spellings


def _spellings(k: Kind):
    return [
        k.kind,
        k.kind.rstrip("s"),
        k.table,
        k.label,
        k.label.replace(" ", "-"),
        k.label.replace(" ", "_"),
        k.label.upper(),
        k.group,
    ]


@pytest.mark.parametrize("k", KINDS, ids=lambda k: k.kind)
def test_every_spelling_of_every_kind_resolves(k):
    reg = Registry(entry_points=lambda group: [_ep("x", "no_such_mod:X", group, "pkg")] if group == k.group else [])
    for spelling in _spellings(k):
        assert kind_of(spelling) is k, spelling
        assert reg.names(spelling) == ["x"], spelling
    assert kind_of(k) is k
    assert TABLES[k.table] is k
    assert k.group == f"uvservo.{k.kind}"


def test_the_kind_table():
    assert [(k.kind, k.table, k.label) for k in KINDS] == [
        ("robots", "robot", "robot"),
        ("cameras", "camera", "camera"),
        ("feature_extractors", "extractor", "feature extractor"),
        ("projective_features", "feature", "projective feature"),
        ("jacobian_estimators", "estimator", "jacobian estimator"),
        ("control_laws", "control", "control law"),
    ]
    assert _kind_table_problems(KINDS) == []


def _kind_table_problems(kinds) -> list[str]:
    """What is wrong with a table of kinds: every interface an abstract Component, groups and tables unique."""
    problems = []
    for k in kinds:
        if not (isinstance(k.interface, type) and issubclass(k.interface, Component)):
            problems.append(f"{k.kind}: interface {k.interface!r} is not a subclass of Component")
        elif not (isinstance(k.interface, abc.ABCMeta) and k.interface.__abstractmethods__):
            problems.append(f"{k.kind}: interface {k.interface.__name__} is not an ABC with abstract members")
        if k.group != "uvservo." + k.kind:
            problems.append(f"{k.kind}: group {k.group!r}")
    for field in ("kind", "group", "table", "label", "interface"):
        values = [getattr(k, field) for k in kinds]
        if len(set(values)) != len(values):
            problems.append(f"{field} repeated")
    return problems


def test_a_spoilt_kind_table_is_caught():
    class Concrete(Component):
        pass

    spoilt = (
        *KINDS,
        Kind("others", "uvservo.robots", "robot", "other", Concrete),
        Kind("plain", "uvservo.plain", "plain", "plain", dict),
    )
    problems = _kind_table_problems(spoilt)
    assert "others: interface Concrete is not an ABC with abstract members" in problems
    assert "plain: interface <class 'dict'> is not a subclass of Component" in problems
    assert "others: group 'uvservo.robots'" in problems
    assert {"group repeated", "table repeated"} <= set(problems)
    assert "kind repeated" not in problems


@pytest.mark.parametrize(
    "spelling, suggestion",
    [("jacobian-estimater", "jacobian_estimator"), ("robts", "robots"), ("uvservo.camras", "uvservo.cameras")],
)
def test_an_unknown_kind_suggests_and_lists(spelling, suggestion):
    with pytest.raises(UnknownComponentError) as info:
        kind_of(spelling)
    assert str(info.value) == (
        f"Unknown component kind '{spelling}'. Did you mean '{suggestion}'? "
        "Kinds: robots, cameras, feature_extractors, projective_features, jacobian_estimators, control_laws."
    )
    with pytest.raises(UnknownComponentError, match="Unknown component kind"):
        Registry(entry_points=lambda group: []).make(spelling, "x")
