"""Monte-Carlo robustness studies: one scenario (or a few) over many variants, in parallel.

A study file (:mod:`wbc.sweep.study`) names the scenario, the fields to vary (a grid or random
draws, times seeds), the metrics to collect and what counts as success. Each variant is an
ordinary run, built, simulated and measured exactly as ``wbc run`` does it
(:mod:`wbc.sweep.runner`), on a local process pool or on Ray (:mod:`wbc.sweep.executors`). The
rows go to a resumable ``results.csv`` (:mod:`wbc.sweep.store`), and the plots are drawn from it
(:mod:`wbc.sweep.plots`)::

    from wbc.sweep import run_study
    run = run_study("stiffness_mismatch", "out/stiffness_mismatch", workers=2)
    print(run.counts)                     # {'ok': 180, 'aborted': 9}
"""

from wbc.sweep.engine import StudyRun, run_study, summary
from wbc.sweep.store import read_table
from wbc.sweep.study import LoadedStudy, StudySpec, bundled_studies, load_study
from wbc.sweep.variants import Variant, make_variants

__all__ = [
    "LoadedStudy",
    "StudyRun",
    "StudySpec",
    "Variant",
    "bundled_studies",
    "load_study",
    "make_variants",
    "read_table",
    "run_study",
    "summary",
]
