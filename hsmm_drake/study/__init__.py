"""The perturbation study: skills x weightings x perturbations x seeds, described in YAML, run
serially or on Dask, written to a resumable Parquet dataset and reported.

- :mod:`.spec`: the study file, validated and expanded into run specs (:func:`load_study`);
- :mod:`.tasks`: the pure task functions (learn, unperturbed run, batch of runs);
- :mod:`.measure` and :mod:`.results`: the typed per-run metrics and the Parquet dataset;
- :mod:`.engine`: :func:`run_study` (serial, Dask LocalCluster, existing Dask cluster);
- :mod:`.report`: :func:`make_report` (figures and a Markdown summary);
- :mod:`.cli`: the ``study`` and ``report`` subcommands.

The perturbation types themselves are in :mod:`hsmm_drake.perturbations`.
"""

from .engine import run_study
from .report import make_report
from .spec import Study, StudyError, load_study, study_from_dict

__all__ = ["Study", "StudyError", "load_study", "study_from_dict", "run_study", "make_report"]
