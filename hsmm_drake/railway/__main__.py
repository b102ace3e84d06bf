"""``python -m hsmm_drake.railway [PATH]``: regenerate the track URDF."""

from hsmm_drake.railway.urdf import main

main()
