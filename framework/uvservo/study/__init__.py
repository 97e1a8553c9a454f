"""One harness for every study: run one config, run many, write the results.

- :func:`run` runs one config (a resolved mapping, or a file and ``--set``
  overrides) and returns a :class:`Row`, the one row type of every study;
  :func:`run_jobs` runs a list of :class:`Job` (what the workers run), and
  :func:`run_all` runs many on an executor and gives their rows in order
  (the jobs of one config on many goals: :mod:`~uvservo.study.goals`).
- :class:`Executor` runs many items serially, in worker processes or on Dask
  (a local cluster or a scheduler's address), and is the only pool.
- The studies are plans of jobs handed to it: :mod:`uvservo.study.compare`
  (``uvservo compare``), :mod:`uvservo.study.reproduce` (``uvservo
  reproduce``) and the sweep (``uvservo sweep``: :mod:`~uvservo.study.spec`,
  :mod:`~uvservo.study.plan`, :mod:`~uvservo.study.sweep`,
  :mod:`~uvservo.study.report`, :mod:`~uvservo.study.store`).
- Tables (:mod:`~uvservo.study.tables`), figures
  (:mod:`~uvservo.study.figures`) and the command line
  (:mod:`~uvservo.study.commands`) are shared by all three. Every file goes
  through :mod:`uvservo.output`.

Every module, these names' included, is imported when first used, so that
importing :mod:`uvservo.study.commands` (for ``uvservo --help``) stays cheap.
"""

from __future__ import annotations

from uvservo import lazy_names

#: module -> the public names it defines, loaded on first use
_PUBLIC = {
    "uvservo.study.core": "Row Job run run_jobs run_all",
    "uvservo.study.execute": "Executor",
}
__all__ = ["Row", "Job", "run", "run_jobs", "run_all", "Executor"]

__getattr__, __dir__ = lazy_names("uvservo.study", _PUBLIC, globals())
