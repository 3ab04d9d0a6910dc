"""Track irregularity probabilistic model (TIPM, MODEL.md §6, paper §4.2, Xu & Zhai 2017).

From a long record r(x) the TIPM replaces one long coupled run by a few short ones. Where each
step lives:

1. :mod:`.statistics` — :func:`segment_psds` splits the record into N segments of equal length
   and estimates each segment's spatial PSD (``orchestrator.results.statistics.spatial_psd``, Welch) on
   one common frequency grid, optionally averaged over fractional-octave bands (``smoothing``).
2. :mod:`.statistics` — :func:`fit_distribution` fits, at every grid frequency, a lognormal
   (default) or gamma distribution to the N segment values by matching their sample mean and
   variance, and measures the fit (Kolmogorov–Smirnov distance per frequency).
3. :mod:`.sampling` — :func:`draw_psds` draws Ñ ≪ N representative PSDs from the fitted
   distributions through a Gaussian copula whose correlation is the empirical correlation of the
   segments' normal scores (or independently, ``correlation="independent"``);
   :func:`sample_profile` turns each into a seeded random-phase sample (:func:`tabulated_psd`,
   ``irregularity.generate_profile``) and :func:`run_profile` into the profile a run reads.
4. :mod:`.execution` — :func:`run_tipm` writes each sample (and one stretch of the record for
   the long reference run) as a profile file and runs the coupled model on each on the study
   engine (``orchestrator.study.engine``: Dask, each run a ``vtim run`` process).
5. :mod:`.statistics` — :func:`compare`: PDFs and ensemble-average PSDs of four responses, long
   run against TIPM; :mod:`.report` — :func:`analyse` and :func:`markdown_table` (with the cost
   of both); :mod:`.plots` — paper Figs. 7–8; :mod:`.cli` — ``vtim tipm``.

Units: x, wavelengths in m; n in cycles/m; spatial PSDs in m²/(cycles/m); time PSDs in
unit²/Hz. See docs/tipm.md for the method, the choices and the demo figures.

The names below are importable from here; the modules load on first use (``vtim`` imports this
package for every command, to register ``vtim tipm``).
"""
from __future__ import annotations

import importlib

from .cli import main, register
from .common import CORRELATIONS, FAMILIES, TipmError

_WHERE = {
    "statistics": ("SegmentPsds", "PsdDistribution", "split_record", "segment_psds", "fit_distribution",
                   "RESPONSES", "read_responses", "compare"),
    "sampling": ("draw_psds", "tabulated_psd", "sample_profile", "run_profile"),
    "execution": ("TipmConfig", "run_tipm"),
    "report": ("analyse", "markdown_table"),
    "plots": ("plot_pdfs", "plot_psds", "plot_irregularity"),
}
_MODULE_OF = {name: module for module, names in _WHERE.items() for name in names}

__all__ = ["TipmError", "FAMILIES", "CORRELATIONS", "register", "main", *_MODULE_OF]


def __getattr__(name: str):
    if name in _MODULE_OF:
        return getattr(importlib.import_module(f".{_MODULE_OF[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
