"""The entry-point registry: lazy listing, loading, and its errors."""

import sys
import types

import pytest

import uvservo
from uvservo.errors import ConfigError, RegistryError, UnknownComponentError
from uvservo.kinds import KINDS
from uvservo.registry import Registry

from helpers import entry_point


_ep = entry_point


def _registry(*eps):
    def source(group):
        return [ep for ep in eps if ep.group == group]

    return Registry(entry_points=source)


def test_every_kind_has_builtins():
    comps = uvservo.list_components()
    assert list(comps) == [k.kind for k in KINDS]
    for kind in comps:
        assert comps[kind], f"no built-in {kind}"
        for entry in comps[kind]:
            assert entry.distribution == "uvservo"


def test_listing_imports_nothing():
    # a fake module path that would fail if imported
    reg = _registry(_ep("ghost", "uvservo_no_such_module_abc:Ghost", "uvservo.robots", "ghost-dist"))
    assert reg.names("robots") == ["ghost"]
    assert "uvservo_no_such_module_abc" not in sys.modules


def test_unknown_name_suggests_closest_and_lists_available():
    with pytest.raises(UnknownComponentError) as info:
        uvservo.make("jacobian_estimators", "brodyen")
    msg = str(info.value)
    assert "Unknown jacobian estimator 'brodyen'" in msg
    assert "Did you mean 'broyden'?" in msg
    assert "Available: " in msg and "broyden" in msg


def test_unknown_kind():
    with pytest.raises(UnknownComponentError, match="Unknown component kind 'robts'.*Did you mean 'robots'"):
        Registry().names("robts")


def test_duplicate_name_from_two_distributions_names_both():
    reg = _registry(
        _ep("pinhole", "a_mod:Cam", "uvservo.cameras", "dist-a"),
        _ep("pinhole", "b_mod:Cam", "uvservo.cameras", "dist-b"),
    )
    assert reg.names("cameras") == ["pinhole"]  # listing still works
    assert [e.distribution for e in reg.entries("cameras")] == ["dist-a", "dist-b"]
    with pytest.raises(RegistryError) as info:
        reg.load("cameras", "pinhole")
    msg = str(info.value)
    assert "'pinhole' is registered twice" in msg
    assert "dist-a" in msg and "dist-b" in msg and "a_mod:Cam" in msg and "b_mod:Cam" in msg


def test_same_entry_seen_twice_is_not_a_duplicate():
    ep = _ep("ghost", "uvservo_no_such_module_abc:Ghost", "uvservo.robots", "ghost-dist")
    reg = _registry(ep, ep)
    assert [e.distribution for e in reg.entries("robots")] == ["ghost-dist"]
    with pytest.raises(RegistryError, match="ModuleNotFoundError"):
        reg.load("robots", "ghost")


def test_everything_about_a_kind_derives_from_the_one_table():
    import uvservo.config as config
    import uvservo.interfaces as interfaces
    import uvservo.registry as registry
    from uvservo.config import PipelineConfig
    from uvservo.kinds import BY_KIND, ROLES, TABLES

    assert tuple(PipelineConfig.model_fields)[: len(KINDS)] == tuple(k.table for k in KINDS)
    assert list(TABLES) == [k.table for k in KINDS] == [k.role for k in KINDS] == list(ROLES)
    assert list(BY_KIND) == [k.kind for k in KINDS]
    assert [ROLES[k.role] for k in KINDS] == [k.interface for k in KINDS]
    assert [k.group for k in KINDS] == [f"uvservo.{k.kind}" for k in KINDS]
    for k in KINDS:
        assert issubclass(k.interface, interfaces.Component) and k.interface.__module__ == "uvservo.interfaces"
    # the old declarations are gone
    assert not hasattr(config, "COMPONENT_TABLES")
    assert "KINDS" not in registry.__all__ and registry.KINDS is KINDS
    assert uvservo.KINDS is KINDS


def test_plugin_import_failure_names_plugin_distribution_and_cause():
    reg = _registry(_ep("ghost", "uvservo_no_such_module_abc:Ghost", "uvservo.robots", "ghost-dist"))
    with pytest.raises(RegistryError) as info:
        reg.load("robots", "ghost")
    msg = str(info.value)
    assert "'ghost'" in msg and "ghost-dist" in msg and "ModuleNotFoundError" in msg


def test_entry_that_is_not_a_subclass_is_rejected(monkeypatch):
    mod = types.ModuleType("uvservo_fake_plugin_mod")

    class NotACamera:
        pass

    mod.NotACamera = NotACamera
    monkeypatch.setitem(sys.modules, "uvservo_fake_plugin_mod", mod)
    reg = _registry(_ep("fake", "uvservo_fake_plugin_mod:NotACamera", "uvservo.cameras", "fake-dist"))
    with pytest.raises(RegistryError, match="not a subclass of uvservo.interfaces.Camera"):
        reg.load("cameras", "fake")


def test_incomplete_implementation_is_rejected(monkeypatch):
    mod = types.ModuleType("uvservo_fake_plugin_mod2")

    class HalfCamera(uvservo.Camera):
        @property
        def image_size(self):
            return (10, 10)

    mod.HalfCamera = HalfCamera
    monkeypatch.setitem(sys.modules, "uvservo_fake_plugin_mod2", mod)
    reg = _registry(_ep("half", "uvservo_fake_plugin_mod2:HalfCamera", "uvservo.cameras", "fake-dist"))
    # read from the interface, so the test follows it when its methods change
    missing = ", ".join(sorted(uvservo.Camera.__abstractmethods__ - {"image_size"}))
    with pytest.raises(RegistryError, match=f"does not implement: {missing}$"):
        reg.load("cameras", "half")


def test_make_validates_parameters():
    cam = uvservo.make("cameras", "pinhole", focal_length_px=600)
    assert cam.config.focal_length_px == 600
    with pytest.raises(ConfigError) as info:
        uvservo.make("cameras", "pinhole", focal_lenght_px=600)
    msg = str(info.value)
    assert "focal_lenght_px" in msg and "did you mean 'focal_length_px'" in msg
    with pytest.raises(ConfigError, match="focal_length_px"):
        uvservo.make("cameras", "pinhole", focal_length_px=-1)


def test_runtime_registration_uses_the_same_checks():
    reg = Registry()
    with pytest.raises(RegistryError, match="not a subclass"):
        reg.register("cameras", "bad", object)
    cls = reg.load("cameras", "pinhole")
    with pytest.raises(RegistryError, match="already registered"):
        reg.register("cameras", "pinhole", cls)
    reg.register("cameras", "pinhole-copy", cls)
    assert "pinhole-copy" in reg.names("cameras")


# ---------------------------------------------------------------- hardware: resources, close(), optional methods

import numpy as np
from pydantic import Field

from uvservo.component import Component, ComponentConfig


class _ArmConfig(ComponentConfig):
    rate_hz: float = Field(100.0, gt=0)


class _Arm(uvservo.Robot):
    """A robot behind a driver handle, which is not config."""

    Config = _ArmConfig
    required_resources = ("driver",)

    def __init__(self, config=None, *, resources=None, **params):
        super().__init__(config, resources=resources, **params)
        self.driver = self.resources["driver"]
        self.closed = 0

    n_joints = property(lambda self: 1)
    joint_limits = property(lambda self: np.array([[-1.0, 1.0]]))
    q = property(lambda self: np.zeros(1))

    def apply_velocity(self, qdot, dt):
        self.driver.append((np.asarray(qdot).tolist(), dt))

    def close(self):
        self.closed += 1


def _arm_registry():
    reg = Registry(entry_points=lambda group: [])
    reg.register("robots", "arm", _Arm)
    return reg


def test_make_passes_resources_to_a_component_that_declares_them():
    driver: list = []
    arm = _arm_registry().make("robot", "arm", resources={"driver": driver}, rate_hz=50)
    assert arm.driver is driver and arm.resources == {"driver": driver} and arm.config.rate_hz == 50
    arm.apply_velocity([0.1], 0.5)
    assert driver == [([0.1], 0.5)]
    arm.close()
    assert arm.closed == 1


@pytest.mark.parametrize("resources", [None, {}, {"drvier": []}])
def test_missing_resource_names_it_the_component_and_how_to_pass_it(resources):
    with pytest.raises(RegistryError) as info:
        _arm_registry().make("robots", "arm", resources=resources)
    msg = str(info.value)
    assert "robot 'arm'" in msg and "resource 'driver'" in msg and "not config" in msg
    assert "make('robots', 'arm', resources={" in msg


def test_module_level_make_takes_resources(monkeypatch):
    import uvservo.registry as registry

    monkeypatch.setattr(registry, "_default", _arm_registry())
    assert uvservo.make("robots", "arm", resources={"driver": []}).resources["driver"] == []
    with pytest.raises(RegistryError, match="resource 'driver'"):
        uvservo.make("robots", "arm")


def test_components_without_resources_are_built_as_before_and_refuse_them():
    cam = uvservo.make("cameras", "pinhole")
    assert cam.resources == {} and type(cam).required_resources == ()
    with pytest.raises(RegistryError, match="camera 'pinhole' takes no resources.*: handle"):
        uvservo.make("cameras", "pinhole", resources={"handle": object()})


def test_direct_construction_checks_resources_too():
    with pytest.raises(RegistryError, match="component _Arm needs the runtime resource 'driver'"):
        _Arm()
    assert _Arm(resources={"driver": []}).resources == {"driver": []}


def test_a_class_declaring_resources_must_take_them():
    class NoResources(_Arm):
        def __init__(self, config=None):  # neither resources nor **kwargs
            Component.__init__(self, config)

    class BadDeclaration(_Arm):
        required_resources = "driver"  # a string, not a tuple

    reg = Registry(entry_points=lambda group: [])
    with pytest.raises(RegistryError, match="declares required_resources \\('driver',\\).*takes no keyword 'resources'"):
        reg.register("robots", "no-resources", NoResources)
    with pytest.raises(RegistryError, match="required_resources must be a tuple of resource names"):
        reg.register("robots", "bad-declaration", BadDeclaration)


def test_close_is_an_interface_method_that_does_nothing_by_default():
    cam = uvservo.make("cameras", "pinhole")
    assert cam.close() is None and cam.close() is None  # safe to repeat
    assert "close" in vars(Component) and "every exit path" in Component.close.__doc__


def test_add_reference_samples_is_an_interface_method_with_a_default():
    est = uvservo.make("jacobian_estimators", "broyden")
    assert type(est).add_reference_samples is uvservo.JacobianEstimator.add_reference_samples
    est.reset(2, 3)
    assert est.add_reference_samples(np.zeros((4, 2)), np.zeros((4, 3))) is None
    # the built-in that uses the samples overrides it with the interface's signature
    lsq = uvservo.load("jacobian_estimators", "least-squares")
    assert lsq.add_reference_samples is not uvservo.JacobianEstimator.add_reference_samples


def test_registry_checks_the_signatures_of_close_and_add_reference_samples():
    class BadClose(_Arm):
        def close(self, force):  # callers pass nothing
            pass

    class GoodEstimator(uvservo.JacobianEstimator):
        def reset(self, n_joints, n_features):
            pass

        def update(self, q, s):
            pass

        def jacobian(self, q):
            return np.zeros((1, 1))

        def add_reference_samples(self, q, s):
            pass

    class BadEstimator(GoodEstimator):
        def add_reference_samples(self, samples):
            pass

    reg = Registry(entry_points=lambda group: [])
    with pytest.raises(RegistryError, match="extra argument 'force' has no default"):
        reg.register("robots", "bad-close", BadClose)
    reg.register("jacobian_estimators", "good", GoodEstimator)
    with pytest.raises(RegistryError, match="add_reference_samples.*does not match JacobianEstimator"):
        reg.register("jacobian_estimators", "bad", BadEstimator)
