"""The model railway task (Sec. IV, Fig. 3 bottom): GMM keeps the train on its track after a

    python diagrams/railway.py [options]      (the same as: hsmm-drake railway [options])

A thin entry point: the experiment is ``hsmm_drake.cli.railway`` (``--help`` lists the options).
"""

import sys

from hsmm_drake.cli import main

if __name__ == "__main__":
    sys.exit(main(["railway", *sys.argv[1:]]))
