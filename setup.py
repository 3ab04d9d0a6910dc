"""Build configuration beyond pyproject.toml: the compiled stepping kernels of the track and of
the vehicle, plain C extensions (fmu_track/_kernels.c over track_core.h, contact_core.h and interp.h, fmu_vehicle/_kernels.c
over affine.h; one per package, as the two FMUs never bundle each other's package), and the
compiled monolithic loop (orchestrator/coupling/_monolithic.c), which includes both packages' headers so
that it runs their very code, and the compiled feedthrough loop over native FMUs
(orchestrator/coupling/_fmi_loop.c, over contact_core.h). All are optional: where no C compiler is found the install still
succeeds and the models step on their numpy paths (fmu_track/kernels.py says which path the
track uses), the monolithic and feedthrough schemes in Python."""
from setuptools import Extension, setup

FLAGS = ["-O3", "-fno-math-errno", "-ffp-contract=off"]
TRACK = ["fmu_track/track_core.h", "fmu_track/contact_core.h", "fmu_track/interp.h"]
VEHICLE = ["fmu_vehicle/affine.h", "fmu_vehicle/newmark_core.h"]
setup(ext_modules=[Extension("fmu_track._kernels", ["fmu_track/_kernels.c"], depends=TRACK, optional=True,
                             extra_compile_args=FLAGS),
                   Extension("fmu_vehicle._kernels", ["fmu_vehicle/_kernels.c"], depends=VEHICLE, optional=True,
                             extra_compile_args=FLAGS),
                   Extension("orchestrator.coupling._monolithic", ["orchestrator/coupling/_monolithic.c"], depends=TRACK + VEHICLE,
                             include_dirs=["fmu_track", "fmu_vehicle"], optional=True, extra_compile_args=FLAGS),
                   Extension("orchestrator.coupling._fmi_loop", ["orchestrator/coupling/_fmi_loop.c"], depends=TRACK,
                             include_dirs=["fmu_track"], optional=True, extra_compile_args=FLAGS)])
