"""uvservo: uncalibrated visual servoing with projective features.

Build components by name with :func:`make`, compose them in a
:class:`Pipeline`, and run a scenario::

    import uvservo
    pipe = uvservo.Pipeline.from_config(uvservo.load_config("examples/configs/trifocal_b.toml"))
    record = pipe.run()  # in simulation, on the config's scenario

``pipe.servo()`` is the same loop for a real arm and camera.

Importing ``uvservo`` imports nothing else: each public name below is loaded
from its module when first used (``uvservo.make`` loads the registry,
``uvservo.Scene`` the simulation), so that importing the pure functions
(``uvservo.math``, ``uvservo.geometry``, ``uvservo.estimation``) loads
neither pydantic nor the rest of the framework.
"""

__version__ = "0.1.0"

#: module -> the public names it defines, loaded on first use
_PUBLIC = {
    "uvservo.registry": "make load list_components Registry",
    "uvservo.kinds": "KINDS",
    "uvservo.pipeline": "Pipeline",
    "uvservo.servo": "Servo Teaching",
    "uvservo.record": "ServoRecord STATUSES",
    "uvservo.config": "load_config parse_config ComponentConfig PipelineConfig RunConfig ScenarioConfig",
    "uvservo.interfaces": "Robot Camera FeatureExtractor ProjectiveFeature JacobianEstimator ControlLaw "
    "Observation ImagePoints",
    "uvservo.sim": "Scene RunRecord simulate World",
    "uvservo.errors": "UvservoError ConfigError RegistryError UnknownComponentError ServoFault "
    "DegenerateGeometryError LostFeaturesError SingularJacobianError UnreachableError JointLimitError OutputError ComponentFault",
}
def lazy_names(package: str, public: dict[str, str], namespace: dict):
    """``(__getattr__, __dir__)`` of a package whose public names load from their modules on first use.

    ``public`` maps a module to the space-separated names it defines;
    ``namespace`` is the package's ``globals()``, where each name is kept
    once looked up. ``uvservo`` and ``uvservo.study`` use it, so that
    importing them (or ``uvservo.cli``) loads nothing else.
    """
    where = {name: module for module, names in public.items() for name in names.split()}

    def __getattr__(name: str):
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        import importlib

        value = getattr(importlib.import_module(module), name)
        namespace[name] = value  # looked up once
        return value

    def __dir__() -> list[str]:
        return sorted({*namespace, *where})

    return __getattr__, __dir__


__getattr__, __dir__ = lazy_names("uvservo", _PUBLIC, globals())
__all__ = ["__version__", "lazy_names", *(n for names in _PUBLIC.values() for n in names.split())]
