"""Keep a Python thread state for each foreign thread that calls a pythonfmu FMU: the vehicle
package's own copy of fmu_track/threads.py, whose docstring says why (a vehicle FMU bundles its
own package only)."""
import ctypes
import threading

_KEPT: set[int] = set()


def keep_thread_state(_ident=threading.get_ident) -> None:
    """Make the calling thread's Python thread state permanent (once per thread; then a set look-up)."""
    if (ident := _ident()) not in _KEPT:
        _KEPT.add(ident)
        ctypes.pythonapi.PyGILState_Ensure()
