"""Run a perturbation study: ``python diagrams/study.py STUDY.yaml --out DIR [--engine serial|dask]
[--scheduler tcp://HOST:8786] [--workers N]`` (the same as ``hsmm-drake study``).

    python diagrams/study.py studies/smoke.yaml --out outputs/smoke --engine serial
"""

from hsmm_drake.study.cli import main_study

if __name__ == "__main__":          # the guard matters: Dask's worker processes re-import __main__
    raise SystemExit(main_study())
