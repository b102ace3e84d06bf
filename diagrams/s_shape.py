"""The paper's S-shape experiment (Sec. III, Fig. 2): six weightings, normal and held.

    python diagrams/s_shape.py [options]      (the same as: hsmm-drake s-shape [options])

A thin entry point: the experiment is ``hsmm_drake.cli.s_shape`` (``--help`` lists the options).
"""

import sys

from hsmm_drake.cli import main

if __name__ == "__main__":
    sys.exit(main(["s-shape", *sys.argv[1:]]))
