"""Build configuration beyond pyproject.toml: the compiled stepping kernels of the track and of
the vehicle, plain C extensions (fmu_track/_kernels.c, fmu_vehicle/_kernels.c, no headers
beyond Python's; one per package, as the two FMUs never bundle each other's package). They are
optional: where no C compiler is found the install still succeeds and both models step on
their numpy paths (fmu_track/kernels.py says which path the track uses)."""
from setuptools import Extension, setup

FLAGS = ["-O3", "-fno-math-errno", "-ffp-contract=off"]
setup(ext_modules=[Extension("fmu_track._kernels", ["fmu_track/_kernels.c"], optional=True, extra_compile_args=FLAGS),
                   Extension("fmu_vehicle._kernels", ["fmu_vehicle/_kernels.c"], optional=True,
                             extra_compile_args=FLAGS)])
