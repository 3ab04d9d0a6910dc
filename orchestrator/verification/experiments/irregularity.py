"""Rail irregularities against the spectrum they are drawn from: octave powers of the Chinese
spectrum in closed form and of ensembles of generated profiles."""
from __future__ import annotations

import numpy as np

from .common import CHINA_PIECES


def chinese_octave_targets(edges) -> np.ndarray:
    """∫G dn (m²) of the TB/T 3352 spectrum over each [lo, hi) in ``edges`` (cycles/m), in
    closed form: ∫A n^-k dn = A (hi^(1-k) − lo^(1-k))/(1 − k) on each piece."""
    out = []
    for lo, hi in edges:
        total = 0.0
        for a, b, A, k in CHINA_PIECES:
            l, h = max(lo, a), min(hi, b)
            if h > l:
                total += A * (h ** (1 - k) - l ** (1 - k)) / (1 - k)
        out.append(total * 1e-6)  # mm² → m²
    return np.array(out)


def octaves(n_lo: float, n_hi: float) -> list[tuple[float, float]]:
    """Octave bands from ``n_lo`` upwards, the last one cut at ``n_hi``."""
    edges = [n_lo]
    while edges[-1] * 2 < n_hi * 0.999:
        edges.append(edges[-1] * 2)
    return list(zip(edges, edges[1:] + [n_hi]))


def psd_ensemble(seeds, length: float, dx: float, segment: float, generator: str = "cosine-sum") -> dict:
    """Ensemble-average Welch PSD of Chinese-spectrum samples from the generator (and each
    sample's, ``G_each``, for the spread across samples), and the mean square of the samples.
    ``generator``: "cosine-sum" (``generate_profile``) or "blocks" (the :class:`BlockProfile`
    that ``vtim run`` uses, read every ``dx``)."""
    from ... import excitation as irr
    from ...results.statistics import welch_psd

    if generator == "blocks":
        x = np.arange(0.0, length, dx)
        samples = [irr.BlockProfile("china-ballastless", seed=s).at(x) for s in seeds]
    else:
        samples = [irr.generate_profile("china-ballastless", length, dx, seed=s).r for s in seeds]
    each = [welch_psd(r, 1.0 / dx, nperseg=int(round(segment / dx))) for r in samples]
    n, g_each = each[0][0], np.array([g for _, g in each])
    return {"n": n, "G": g_each.mean(axis=0), "G_each": g_each,
            "mean_square": float(np.mean([np.mean(r**2) for r in samples]))}


def octave_powers(n: np.ndarray, g: np.ndarray, bands) -> np.ndarray:
    """Σ G Δn of a PSD estimate over each band [lo, hi)."""
    dn = n[1] - n[0]
    return np.array([g[(n >= lo) & (n < hi)].sum() * dn for lo, hi in bands])
