"""Parameter studies: one experiment swept over its keys, on local cores or a Dask cluster.

Data flow, one module each: :mod:`~armtrack.study.axes` (axes and the points drawn from them)
→ :mod:`~armtrack.study.spec` (the study file, its runs and chunks, validation) →
:mod:`~armtrack.study.runner` (one chunk simulated on a worker) →
:mod:`~armtrack.simulation.executors` (local processes or Dask) →
:mod:`~armtrack.study.storage` (Parquet parts, results.parquet, study.json, resume) →
:mod:`~armtrack.study.plots` (heat map, line plot). :mod:`~armtrack.study.sweep` runs it
all; :mod:`~armtrack.io.tables` holds the pandas layouts of single results.

pandas and pyarrow (tables) and dask.distributed (the ``dask`` executor) come with the
``armtrack[study]`` extra; they are imported only when used.
"""

from armtrack.study.axes import Axis, draw_points, run_seed
from armtrack.study.spec import Chunk, Run, Study, load_study, study_from_dict, validate_study
from armtrack.study.storage import read_results
from armtrack.study.sweep import StudyRun, run_study

__all__ = [
    "Axis",
    "Chunk",
    "Run",
    "Study",
    "StudyRun",
    "draw_points",
    "load_study",
    "read_results",
    "run_seed",
    "run_study",
    "study_from_dict",
    "validate_study",
]
