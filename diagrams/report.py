"""Figures and a Markdown summary of a perturbation study: ``python diagrams/report.py DIR``
(``hsmm-drake report`` once registered in the CLI)."""

from hsmm_drake.study.cli import main_report

if __name__ == "__main__":
    raise SystemExit(main_report())
