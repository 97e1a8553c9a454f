"""``uvservo reproduce``'s logic, kept at this name for the command line and older imports: see :mod:`uvservo.study.reproduce`."""

from uvservo.study.reproduce import (
    CONFIGS,
    EXPERIMENTS,
    NU_ESTIMATORS,
    ROBOTS,
    Experiment,
    doc_markers,
    doc_table,
    experiments,
    reproduce,
    update_doc,
)

__all__ = ["CONFIGS", "EXPERIMENTS", "NU_ESTIMATORS", "ROBOTS", "Experiment", "experiments", "reproduce", "doc_table",
           "doc_markers", "update_doc"]
