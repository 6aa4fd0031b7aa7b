"""Gait sweeps at scale: grids and random samples, local processes or Dask.

* :class:`SweepSpec` (``spec.py``): what is swept, validated before any work;
  the sweepable names, their units and ranges (``parameters.py``);
* :func:`evaluate_point` (``evaluate.py``): one point -> metrics; compiled and
  under the acceleration PD, on the body states of the reduced closed loop in
  one call into generated C (``reduced.py``);
* :class:`SweepStore`, :func:`results_dataset` (``store.py``): the incremental
  JSON-lines result file and its labelled xarray export;
* :func:`run_sweep` (``runner.py``): serial, process-pool or Dask execution;
* ``plots.py``: heat maps and the speed-power scatter with its Pareto front.
"""

from .evaluate import METRICS, evaluate_point
from .runner import SweepError, SweepRun, check_dask_scheduler, check_scheduler, run_sweep
from .spec import SweepSpec, sweepable_names
from .store import SweepStore, read_sweep, results_dataset, results_table

__all__ = ["SweepSpec", "sweepable_names", "evaluate_point", "METRICS", "SweepStore",
           "read_sweep", "results_dataset", "run_sweep", "SweepRun", "SweepError",
           "check_scheduler", "check_dask_scheduler", "results_table"]
