"""``python -m hsmm_drake``: the ``hsmm-drake`` command line."""

import sys

from hsmm_drake.cli import main

sys.exit(main())
