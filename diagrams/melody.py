"""The melody task (Sec. IV, Fig. 3 top): tHSMM keeps the rhythm after a hold, GMM is late.

    python diagrams/melody.py [options]      (the same as: hsmm-drake melody [options])

A thin entry point: the experiment is ``hsmm_drake.cli.melody`` (``--help`` lists the options).
"""

import sys

from hsmm_drake.cli import main

if __name__ == "__main__":
    sys.exit(main(["melody", *sys.argv[1:]]))
