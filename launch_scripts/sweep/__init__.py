"""The experiment runner: a grid of scenario parameters × seeds, resumable, each row the run it
claims to be (launch_scripts/sweep/experiment.py: a run's identity).

    picket sweep EXPERIMENT.toml [--jobs N | --cluster ADDRESS] [--out DIR] [--engine E] [--seeds N] [--set K=V ...]
                 [--record | --record-when EXPR] [--format csv,parquet]
    picket report SWEEP_DIR
    picket rerun SWEEP_DIR RUN_ID [--engine E] [--record] [--viewer]
    picket compare SWEEP_A SWEEP_B [--metrics]

Modules: ``experiment`` (the file, the grid, identities, tasks), ``rows`` (one row, run or
reused, whichever executor runs it), ``runner`` (running the tasks, resuming; the local pool),
``cluster`` and ``remote`` (the rows on a Dask cluster: the driver's and the worker's side),
``display`` (progress), ``cli`` (the commands), ``workers`` (forked and spawned runs), ``table``
(rows and metrics per kind),
``analysis`` and ``report`` (statistics, comparisons, dt convergence, what the seed varies, exact
forms), ``figures``, ``select`` (``--record-when``), ``rerun`` (re-running rows).
"""

from launch_scripts.sweep.experiment import Experiment, read_experiment, scenario_for, set_path
from launch_scripts.sweep.report import compare_metrics, report
from launch_scripts.sweep.report import compare_sweeps as compare
from launch_scripts.sweep.rerun import rerun
from launch_scripts.sweep.runner import sweep
from launch_scripts.sweep.table import read_rows

__all__ = ["Experiment", "compare", "compare_metrics", "read_experiment", "read_rows", "report", "rerun",
           "scenario_for", "set_path", "sweep"]
