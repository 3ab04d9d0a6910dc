"""Build configuration beyond pyproject.toml: the track's compiled stepping kernels, a plain C
extension (fmu_track/_kernels.c, no headers beyond Python's). It is optional: where no C
compiler is found the install still succeeds and the track runs on its numpy path
(fmu_track/kernels.py says which path it uses)."""
from setuptools import Extension, setup

setup(ext_modules=[Extension("fmu_track._kernels", ["fmu_track/_kernels.c"], optional=True,
                             extra_compile_args=["-O3", "-fno-math-errno", "-ffp-contract=off"])])
