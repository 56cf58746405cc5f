"""The package's one C extension; everything else is in pyproject.toml.

The compiled sampled step of planar arms (simulation/_armstep.c, loaded by simulation/native.py).
It is optional: without a C compiler the package installs without it, and the simulator uses its
numpy kernels. (Declared here rather than in pyproject.toml, whose ext-modules table is still
experimental in setuptools, and which other tools' setup() calls run from this folder would read.)
"""
from setuptools import Extension, setup

setup(ext_modules=[Extension("delaycons.simulation._armstep", ["simulation/_armstep.c"], optional=True)])
