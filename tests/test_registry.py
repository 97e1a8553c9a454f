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
