"""Hold the robot yourself: a live Meshcat session in the browser, in real time.

    python diagrams/live.py --task melody [options]      (the same as: hsmm-drake live [options])

A thin entry point: the program is ``hsmm_drake.cli.live`` (``--help`` lists the options).
"""

import sys

from hsmm_drake.cli import main

if __name__ == "__main__":
    sys.exit(main(["live", *sys.argv[1:]]))
