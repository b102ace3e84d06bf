"""``hsmm-drake study STUDY.yaml --out DIR``: the perturbation study (hsmm_drake.study)."""

from __future__ import annotations

from ..study.cli import STUDY_EPILOG, STUDY_HELP, _study_arguments, run_study_command
from ._common import Command

COMMAND = Command("study", STUDY_HELP, _study_arguments, run_study_command, description=STUDY_HELP + "\n\n" + STUDY_EPILOG)
