"""``hsmm-drake report DIR``: figures and a Markdown summary of a study's results."""

from __future__ import annotations

from ..study.cli import REPORT_HELP, _report_arguments, run_report_command
from ._common import Command

COMMAND = Command("report", REPORT_HELP, _report_arguments, run_report_command)
