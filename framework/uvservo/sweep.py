"""``uvservo sweep``'s logic, kept at this name for the command line and older imports.

The sweep lives in :mod:`uvservo.study`: the file (:mod:`~uvservo.study.spec`),
the trials (:mod:`~uvservo.study.plan`), running them
(:mod:`~uvservo.study.sweep`), the rows and summary
(:mod:`~uvservo.study.report`) and the per-trial files (:mod:`~uvservo.study.store`).
"""

from uvservo.study.plan import Sweep, Trial, load_sweep, trial_seed
from uvservo.study.report import ROW_FIELDS, judge, read_trials_csv
from uvservo.study.spec import ConditionsSpec, CriteriaSpec, MethodSpec, ReportSpec, ScenariosSpec, SweepSpec, parse_sweep
from uvservo.study.sweep import rerun_trial, run_sweep

__all__ = ["ScenariosSpec", "ConditionsSpec", "CriteriaSpec", "MethodSpec", "ReportSpec", "SweepSpec", "parse_sweep",
           "load_sweep", "trial_seed", "Trial", "Sweep", "run_sweep", "rerun_trial", "judge", "read_trials_csv", "ROW_FIELDS"]
