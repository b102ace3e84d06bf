"""The robot and scene models of hsmm_drake (data only: package.xml, URDF, SDF, scene YAML).

This folder is installed as the data package ``hsmm_drake.models.data`` (``setup.py``); the code
that finds and parses the models is :mod:`hsmm_drake.models`."""
