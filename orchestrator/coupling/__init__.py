"""The co-simulation master: a vehicle and a track coupled through Hertz contact (MODEL.md §4–5).

=================  ==============================================================
``driver``         :func:`open_pair` (two FMUs instantiated, checked, started static) and
                   :class:`Coupler`, which steps a run with one scheme
``schemes``        the coupling schemes, one class each behind ``Scheme``, their registry
                   ``SCHEMES`` and the choice for ``auto``
``monolithic``     the compiled monolithic loop over the track and vehicle C cores
=================  ==============================================================

The Hertz law and its Newton solve are the track package's (fmu_track/contact.py), which the
track FMU with contact runs too; the FMU instances are :mod:`orchestrator.fmus`.
"""
from .driver import Coupler, FmuPair, make_in_process_slave, open_pair
from .schemes import AUTO, REGISTRY, SCHEMES, choose_scheme, scheme_class

__all__ = ["Coupler", "FmuPair", "open_pair", "make_in_process_slave", "AUTO", "REGISTRY", "SCHEMES",
           "choose_scheme", "scheme_class"]
