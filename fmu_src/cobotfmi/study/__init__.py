"""Sweeps and robustness studies of the co-simulation (``cobot-fmi sweep``), on one
machine or a Dask cluster.

One module per concept:

* :mod:`.settings`: what a study may vary, addressed by name (``poles``,
  ``operator.speed``, ``R0[0]``, ``step_size``, ``plant_perturbation.*``, ...), and
  applying settings to a scenario;
* :mod:`.spec`: the study as data (TOML), checked before anything runs;
* :mod:`.cases`: grid points times seeded random samples, with deterministic case ids;
* :mod:`.metrics`: what a case measured (distances, settling length, steering rate,
  verdict);
* :mod:`.runner`: the coordinator and the case run (serial, LocalCluster, or a given
  Dask scheduler);
* :mod:`.storage`: Parquet parts streamed as cases finish, the CSV export, resuming;
* :mod:`.progress`: the progress bar;
* :mod:`.report`: ``REPORT.md`` and its figures.

Design notes: ``docs/sweeps.md``.
"""

from .cases import Case, case_id, expand
from .metrics import VERDICTS, case_metrics
from .runner import StudyOutcome, run_case, run_study
from .settings import SettingError
from .spec import SpecError, StudySpec, load_spec, parse_spec

__all__ = ["VERDICTS", "Case", "SettingError", "SpecError", "StudyOutcome", "StudySpec", "case_id",
           "case_metrics", "expand", "load_spec", "parse_spec", "run_case", "run_study"]
