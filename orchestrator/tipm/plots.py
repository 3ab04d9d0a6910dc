"""TIPM plots: PDFs and PSDs of the responses, long run against TIPM (paper Figs. 7–8), and the
record's segment PSDs with the fitted distribution and the drawn PSDs."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import excitation as irr
from .statistics import RESPONSES, PsdDistribution, SegmentPsds


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _four_panels(curves: dict, path: Path, draw) -> Path:
    """The four responses in 2 × 2 panels, ``draw(ax, tag, curve, label, unit, factor)`` each."""
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
    for ax, (tag, key) in zip(axes.ravel(), zip("abcd", RESPONSES)):
        if key not in curves:
            ax.set_axis_off()
            continue
        _, _, label, unit, factor = RESPONSES[key]
        draw(ax, tag, curves[key], label, unit, factor)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_pdfs(curves: dict, path: Path) -> Path:
    """Paper Fig. 7 style: PDFs of the responses, long run against TIPM (2 × 2 panels)."""

    def draw(ax, tag, c, label, unit, factor):
        ax.plot(c["pdf_x"] * factor, c["pdf_long"] / factor, "k-", lw=1.4, label="long run (CCM-VTIM)")
        ax.plot(c["pdf_x"] * factor, c["pdf_tipm"] / factor, "r--", lw=1.4, label="TIPM-VTIM")
        ax.set_xlabel(f"{label} [{unit}]")
        ax.set_ylabel(f"PDF [1/{unit}]")
        ax.set_title(f"({tag})", loc="left")
        ax.grid(alpha=0.3)

    return _four_panels(curves, path, draw)


def plot_psds(curves: dict, path: Path, band_hz=(1.0, 200.0)) -> Path:
    """Paper Fig. 8 style: (ensemble-average) PSDs of the responses, long run against TIPM."""

    def draw(ax, tag, c, label, unit, factor):
        f = c["f"]
        sel = f > 0
        ax.loglog(f[sel], c["psd_long"][sel] * factor**2, "k-", lw=1.0, label="long run (CCM-VTIM)")
        ax.loglog(f[sel], c["psd_tipm"][sel] * factor**2, "r--", lw=1.0, label="TIPM-VTIM (ensemble average)")
        ax.axvspan(*band_hz, color="0.9", zorder=0)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel(f"PSD [{unit}²/Hz]")
        ax.set_title(f"({tag}) {label}", loc="left", fontsize=9)
        ax.grid(alpha=0.3, which="both")

    return _four_panels(curves, path, draw)


def plot_irregularity(segments: SegmentPsds, dist: PsdDistribution, drawn: np.ndarray, path: Path,
                      target: irr.Psd | None = None) -> Path:
    """The record's segment PSDs, the fitted per-frequency distribution, the drawn PSDs, and
    the fit quality (KS distance per frequency)."""
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.8), gridspec_kw={"width_ratios": [1.6, 1]})
    n = dist.n
    for row in segments.psd:
        ax1.loglog(n, row * 1e6, color="0.8", lw=0.5)
    lo, hi = (np.array([dist.frozen(j).ppf(q) for j in range(n.size)]) for q in (0.05, 0.95))
    ax1.fill_between(n, lo * 1e6, hi * 1e6, color="tab:blue", alpha=0.2, label="fitted 5–95 %")
    ax1.loglog(n, dist.mean * 1e6, "b-", lw=1.8, label=f"mean of {segments.n_segments} segments")
    for i, row in enumerate(drawn):
        ax1.loglog(n, row * 1e6, "-", lw=0.8, color="tab:red", alpha=0.7,
                   label=f"{len(drawn)} drawn representative PSDs" if i == 0 else None)
    if target is not None:
        ax1.loglog(n, target(n) * 1e6, "k:", lw=1.5, label=f"{target.name} (standard)")
    ax1.set_xlabel("spatial frequency n [1/m]")
    ax1.set_ylabel("PSD [mm²/(1/m)]")
    ax1.set_title(f"(a) segment PSDs ({segments.segment_length:g} m segments)", loc="left", fontsize=9)
    ax1.grid(alpha=0.3, which="both")
    ax1.legend(fontsize=8)
    ax2.semilogx(n, dist.ks, "b.-", lw=0.8, label=f"KS, {dist.family} fit")
    ax2.axhline(dist.ks_critical, color="r", ls="--", lw=1, label="≈5 % critical (0.886/√N)")
    ax2.semilogx(n, np.sqrt(dist.var) / dist.mean, "g.-", lw=0.8, label="coefficient of variation")
    ax2.set_xlabel("spatial frequency n [1/m]")
    ax2.set_title("(b) per-frequency fit", loc="left", fontsize=9)
    ax2.grid(alpha=0.3, which="both")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
