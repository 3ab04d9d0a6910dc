"""Keep a Python thread state for each foreign thread that calls a pythonfmu FMU.

pythonfmu's C wrapper enters Python with ``PyGILState_Ensure`` and leaves with
``PyGILState_Release`` on every FMI call. From a thread Python did not create (the worker
threads of a C++ master such as libcosim) that pair creates and destroys the thread's Python
thread state each time, which costs more than the call itself (measured in libcosim: about
330 µs per step for car + track). :func:`keep_thread_state`, called by a slave on entry, takes
one extra ``PyGILState_Ensure`` per thread and never releases it, so the thread state outlives
the calls (``Release`` then only hands the GIL back). Harmless in a Python thread, where the
state exists anyway.

It is called on every ``doStep``, not once per FMU instance, because the calling thread is only
known at the call: libcosim's thread pool hands each FMU's step to whichever worker thread is
free, so one instance is stepped from several threads, and a thread first seen at step n needs
its state kept from then on. The check that makes it once per thread (a set lookup, about
0.1–0.3 µs) is <1 % of the cheapest ``doStep`` (tens of µs).

Each FMU package keeps its own (fmu_vehicle/threads.py is the vehicle's): an FMU bundles its
own package only.
"""
import ctypes
import threading

_KEPT: set[int] = set()


def keep_thread_state(_ident=threading.get_ident) -> None:
    """Make the calling thread's Python thread state permanent (once per thread; then a set look-up)."""
    if (ident := _ident()) not in _KEPT:
        _KEPT.add(ident)
        ctypes.pythonapi.PyGILState_Ensure()
