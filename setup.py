"""The package's one C extension; everything else is in pyproject.toml.

``delaycons._native``: the compiled kernels of delaycons/csrc (loaded by delaycons/native.py).
It is optional: without a C compiler the package installs without it, and the callers use
their numpy code. (Declared here rather than in pyproject.toml, whose ext-modules table is still
experimental in setuptools, and which other tools' setup() calls run from this folder would read.)
"""
from setuptools import Extension, setup

SOURCES = ["delaycons/csrc/module.c", "delaycons/csrc/armstep.c", "delaycons/csrc/logdet.c", "delaycons/csrc/shiftinvert.c"]

setup(ext_modules=[Extension("delaycons._native", SOURCES, optional=True)])
