"""Study plots: each metric against each swept key, and exceedance probabilities.

* ``plots/vs_<key>.png``: a panel per metric against the swept key ``<key>``; a line per value of
  a second swept key where there is one; where several cases share a point (seeds, or further
  swept keys) the line is their mean and the shading their 5–95 % band (table.ensemble_band).
* ``plots/exceedance.png`` (ensembles): a panel per metric with P(metric > x) over the seeds,
  one curve per sweep point (table.exceedance).

Metrics that are the same in every case are left out, and of the default metrics (all of
summary.json) also those that describe the run rather than its result (:data:`NOT_PLOTTED`).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .table import ensemble_band, exceedance, sweep_points


NOT_PLOTTED = ("distance_m", "speed_m_s", "dt_s", "steps", "statistics_from_m", "peak_rss_mb",
               "contact_iterations_per_step")


def _label(key: str, value) -> str:
    return f"{key.rsplit('.', 1)[-1]} = {value:g}" if isinstance(value, float) else f"{key.rsplit('.', 1)[-1]} = {value!r}"


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def varying_metrics(summaries: dict, metrics) -> list[str]:
    out = []
    for m in metrics:
        values = {summaries[i].get(m) for i in summaries if isinstance(summaries[i].get(m), (int, float))}
        if len(values) > 1:
            out.append(m)
    return out


PANEL_IN = (4.6, 3.4)  # a panel's width and height (in)
MARGINS_IN = {"left": 0.8, "right": 0.2, "bottom": 0.55, "top": 0.95, "wspace": 0.8, "hspace": 0.85}
"""Fixed margins (in) around and between the panels, room for tick labels, axis labels, the
panel titles and, at the top, the figure's title and legend. Fixed rather than
``tight_layout``, which draws every figure once more to measure it (a third of the time)."""


def _panels(n: int):
    plt = pyplot()
    cols = min(3, n)
    rows = math.ceil(n / cols)
    (w, h), m = PANEL_IN, MARGINS_IN
    width, height = w * cols, h * rows
    fig, axes = plt.subplots(rows, cols, figsize=(width, height), squeeze=False)
    inner_w = width - m["left"] - m["right"] - (cols - 1) * m["wspace"]
    inner_h = height - m["bottom"] - m["top"] - (rows - 1) * m["hspace"]
    fig.subplots_adjust(left=m["left"] / width, right=1 - m["right"] / width, bottom=m["bottom"] / height,
                        top=1 - m["top"] / height, wspace=m["wspace"] / (inner_w / cols),
                        hspace=m["hspace"] / (inner_h / rows))
    for ax in axes.ravel()[n:]:
        ax.set_axis_off()
    return plt, fig, axes.ravel()


def _finish(fig, plt, title: str, axes, path: Path) -> Path:
    """The figure's title, one legend for all panels (if its lines have labels), and the file."""
    fig.suptitle(title, fontsize=10, y=1 - 0.12 / fig.get_figheight(), va="top")
    handles, labels = axes[0].get_legend_handles_labels()
    if labels:
        fig.legend(handles, labels, loc="upper center", ncols=max(1, min(len(labels), int(fig.get_figwidth() // 3))),
                   fontsize=8, frameon=False,
                   bbox_to_anchor=(0.5, 1 - 0.38 / fig.get_figheight()))
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _positions(values: list):
    """x positions of swept values: the values if all are numbers, else 0, 1, … with labels."""
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return [float(v) for v in values], None
    return list(range(len(values))), [str(v) for v in values]


def plot_study(study, summaries: dict, metrics, folder: Path) -> list[Path]:
    """Write the plots of a finished study into ``folder`` (created); return their paths."""
    if study.metrics is None:
        metrics = [m for m in metrics if m not in NOT_PLOTTED]
    shown = varying_metrics(summaries, metrics)
    folder = Path(folder)
    if not shown:
        return []
    folder.mkdir(exist_ok=True)
    paths = []
    swept = [k for k in study.keys if len({repr(c.values[k]) for c in study.cases}) > 1]
    for key in swept:
        paths.append(_against(study, summaries, shown, key, next((k for k in swept if k != key), None),
                              folder / f"vs_{key}.png"))
    if study.seeds and len(study.seeds) > 1:
        paths.append(_exceedance(study, summaries, shown, folder / "exceedance.png"))
    return paths


def _against(study, summaries, metrics, key, second, path: Path) -> Path:
    xs = list(dict.fromkeys(c.values[key] for c in study.cases))
    pos, labels = _positions(xs)
    lines = list(dict.fromkeys(c.values[second] for c in study.cases)) if second else [None]
    plt, fig, axes = _panels(len(metrics))
    for ax, metric in zip(axes, metrics):
        for line in lines:
            bands = [ensemble_band(summaries.get(c.id, {}).get(metric) for c in study.cases
                                   if c.values[key] == x and (second is None or c.values[second] == line))
                     for x in xs]
            mean = np.array([b["mean"] if b["n"] else np.nan for b in bands], dtype=float)
            label = _label(second, line) if second else None
            (handle,) = ax.plot(pos, mean, "o-", lw=1.4, ms=4, label=label)
            if any(b["n"] > 1 for b in bands):
                lo = np.array([b["p05"] if b["n"] else np.nan for b in bands], dtype=float)
                hi = np.array([b["p95"] if b["n"] else np.nan for b in bands], dtype=float)
                ax.fill_between(pos, lo, hi, color=handle.get_color(), alpha=0.2, lw=0)
        ax.set_xlabel(key)
        ax.set_title(metric, fontsize=9)
        ax.yaxis.set_major_locator(plt.MaxNLocator(5))
        if labels:
            ax.set_xticks(pos, labels)
        ax.grid(alpha=0.3)
    band = " (mean, 5–95 % band)" if any(len(ids) > 1 for ids in sweep_points(study).values()) else ""
    return _finish(fig, plt, f"{study.name}: metrics against {key}{band}", axes, path)


def _exceedance(study, summaries, metrics, path: Path) -> Path:
    points = sweep_points(study)
    plt, fig, axes = _panels(len(metrics))
    for ax, metric in zip(axes, metrics):
        curves = [(point, *exceedance(summaries.get(i, {}).get(metric) for i in ids)) for point, ids in points.items()]
        values = np.concatenate([x for _, x, _ in curves])
        pad = 0.05 * (np.ptp(values) or abs(values[0]) or 1.0) if values.size else 0.0
        for point, x, p in curves:
            if x.size:  # P = 1 left of the smallest value, 0 from the largest on
                label = ", ".join(_label(k, v) for k, v in zip(study.keys, point)) or "all"
                ax.step(np.r_[x[0] - pad, x, x[-1] + pad], np.r_[1.0, p, 0.0], where="post", lw=1.2, label=label)
        ax.xaxis.set_major_locator(plt.MaxNLocator(4))
        ax.set_xlabel(metric)
        ax.set_ylabel("P(metric > x)")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    if len(points) > 8:  # too many curves to name
        for line in axes[0].get_lines():
            line.set_label("_")
    return _finish(fig, plt, f"{study.name}: exceedance probability over {len(study.seeds)} seeds", axes, path)
