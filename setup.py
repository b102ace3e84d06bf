"""The one build setting pyproject.toml cannot say: the robot and scene models live in the
top-level ``models/`` folder (the design's layout) and are mapped into the package as the data
package ``hsmm_drake.models.data``, so a wheel carries them and an editable install points at
them. Everything else is in pyproject.toml."""

from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["hsmm_drake", "hsmm_drake.*"]) + ["hsmm_drake.models.data"],
    package_dir={"hsmm_drake.models.data": "models"},
    package_data={"hsmm_drake.models.data": ["package.xml", "*/*.urdf", "*/*.sdf", "*/*.yaml"]},
)
