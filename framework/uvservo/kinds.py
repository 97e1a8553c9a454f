"""The six component kinds, declared once.

Every other module that needs a kind's registry key, entry-point group,
pipeline config table (which is also its role in the servo loop and the
pipeline: ``Pipeline.estimator``), human label or interface reads it from
:data:`KINDS`: the registry's groups, the tables of ``PipelineConfig``, the
roles of the loop and the conformance kit's checks all derive from it.
:func:`kind_of` accepts every spelling a user may type::

    kind_of("jacobian_estimators")   # registry key
    kind_of("jacobian_estimator")    # singular
    kind_of("estimator")             # pipeline config table
    kind_of("jacobian estimator")    # label; "jacobian-estimator" too
    kind_of("uvservo.jacobian_estimators")  # entry-point group
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass

from uvservo.component import Component
from uvservo.errors import UnknownComponentError
from uvservo.interfaces import Camera, ControlLaw, FeatureExtractor, JacobianEstimator, ProjectiveFeature, Robot

__all__ = ["Kind", "KINDS", "TABLES", "ROLES", "BY_KIND", "ENTRY_POINT_PREFIX", "kind_of"]

ENTRY_POINT_PREFIX = "uvservo."


@dataclass(frozen=True)
class Kind:
    """One component kind.

    Attributes
    ----------
    kind : str
        Registry key, plural: ``"jacobian_estimators"``.
    group : str
        Entry-point group: ``"uvservo.jacobian_estimators"``.
    table : str
        Table of a pipeline config: ``"estimator"``; also the component's
        role, the name it goes by in ``Pipeline``, ``Servo`` and records
        (``pipeline.estimator``, ``record.config["estimator"]``).
    label : str
        Name in messages: ``"jacobian estimator"``.
    interface : type
        The ABC every component of the kind subclasses.
    """

    kind: str
    group: str
    table: str
    label: str
    interface: type[Component]

    @property
    def role(self) -> str:
        """``"estimator"``: the component's name in ``Pipeline``, ``Servo`` and records (its config table)."""
        return self.table

    @property
    def singular(self) -> str:
        """``"jacobian_estimator"``."""
        return self.label.replace(" ", "_")


def _kind(key: str, table: str, label: str, interface: type[Component]) -> Kind:
    return Kind(key, ENTRY_POINT_PREFIX + key, table, label, interface)


#: every kind, in pipeline order
KINDS: tuple[Kind, ...] = (
    _kind("robots", "robot", "robot", Robot),
    _kind("cameras", "camera", "camera", Camera),
    _kind("feature_extractors", "extractor", "feature extractor", FeatureExtractor),
    _kind("projective_features", "feature", "projective feature", ProjectiveFeature),
    _kind("jacobian_estimators", "estimator", "jacobian estimator", JacobianEstimator),
    _kind("control_laws", "control", "control law", ControlLaw),
)

#: pipeline config table -> kind
TABLES: dict[str, Kind] = {k.table: k for k in KINDS}

#: role in the loop and the pipeline (``"estimator"``) -> the interface its component implements
ROLES: dict[str, type[Component]] = {k.role: k.interface for k in KINDS}

#: registry key (``"jacobian_estimators"``) -> kind
BY_KIND: dict[str, Kind] = {k.kind: k for k in KINDS}


def _normal(spelling: str) -> str:
    return spelling.strip().lower().replace("-", "_").replace(" ", "_")


def _spellings() -> dict[str, Kind]:
    out: dict[str, Kind] = {}
    for k in KINDS:
        for s in (k.kind, k.singular, k.table, k.group):
            out[_normal(s)] = k
    return out


_BY_SPELLING = _spellings()


def kind_of(spelling: str | Kind) -> Kind:
    """The kind ``spelling`` names.

    Parameters
    ----------
    spelling : str or Kind
        Registry key (``"robots"``), singular (``"robot"``), config table
        (``"estimator"``), label with spaces or dashes
        (``"jacobian estimator"``, ``"jacobian-estimator"``) or entry-point
        group (``"uvservo.robots"``); case is ignored.

    Raises
    ------
    UnknownComponentError
        No kind is spelt so; the message suggests the closest spelling and
        lists the kinds.
    """
    if isinstance(spelling, Kind):
        return spelling
    if not isinstance(spelling, str):
        raise UnknownComponentError(
            f"A component kind is a string such as 'jacobian_estimators', got {spelling!r}. "
            f"Kinds: {', '.join(k.kind for k in KINDS)}."
        )
    text = _normal(spelling)
    found = _BY_SPELLING.get(text)
    if found is None and text.startswith(ENTRY_POINT_PREFIX):
        found = _BY_SPELLING.get(text[len(ENTRY_POINT_PREFIX):])
    if found is not None:
        return found
    close = difflib.get_close_matches(text, list(_BY_SPELLING), n=1)
    hint = f" Did you mean '{close[0]}'?" if close else ""
    raise UnknownComponentError(
        f"Unknown component kind '{spelling}'.{hint} Kinds: {', '.join(k.kind for k in KINDS)}."
    )
