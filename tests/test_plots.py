"""Plots and summary of a run (issue 14 item 4): units on every axis, the PSD resolving the
car-body bounce, the marks, fixed-point labels, per-wheel forces and the default start of the
statistics. Monolithic runs in process (no FMU is loaded)."""
from __future__ import annotations

import json
import re

import numpy as np
import pytest

from orchestrator.results.plots import figures
from orchestrator.run import run
from orchestrator.scenario import SETTLING_TIME_S, Scenario

UNIT = re.compile(r"\[[^\]\[]+\]")


@pytest.fixture(scope="module")
def dip_run(tmp_path_factory):
    """300 m over one 10 m cosine dip at 130 m, past the default start of the statistics
    (1.2 s = 116.7 m): a broadband, deterministic excitation of the car body, whose free
    response then rings at its bounce mode."""
    folder = tmp_path_factory.mktemp("plots") / "dip"
    scenario = Scenario(distance_m=300.0, coupling="monolithic",
                        irregularity={"type": "dip", "depth_m": 0.002, "length_m": 10.0, "position_m": 130.0})
    summary = run(scenario, folder, progress=False)
    return scenario, summary, folder


def test_every_axis_label_carries_a_physical_unit(dip_run):
    _, _, folder = dip_run
    names = {"wheel_rail_force", "carbody_acceleration", "rail_displacement", "rail_acceleration",
             "slab_displacement", "irregularity"}
    assert {p.name for p in folder.glob("*.png")} == {f"{name}.png" for name in names}
    figs = figures(folder)
    assert set(figs) == names
    for name, fig in figs.items():
        for ax in fig.axes:
            for label in (ax.get_xlabel(), ax.get_ylabel()):
                assert UNIT.search(label), f"{name}: {label!r} has no [unit]"
                assert "unit" not in label, f"{name}: {label!r}"
        psd_label = fig.axes[-1].get_ylabel()
        assert re.search(r"\[((kN²|\(m/s²\)²|mm²)/Hz|m²/\(1/m\))\]", psd_label), (name, psd_label)
        assert "when moving" not in fig.axes[0].get_xlabel()


def test_psd_of_a_300_m_run_resolves_the_car_body_bounce(dip_run):
    """The car-body acceleration PSD the plot shows has a peak within ±0.15 Hz of the 1.07 Hz
    bounce (vehicle eigenvalues; MODEL.md §3), from the 1.9 s the statistics keep."""
    _, _, folder = dip_run
    ax = figures(folder)["carbody_acceleration"].axes[-1]
    f, p = ax.get_lines()[0].get_xydata().T
    peaks = [f[i] for i in range(1, f.size - 1) if p[i] > p[i - 1] and p[i] >= p[i + 1] and f[i] < 5.0]
    assert any(abs(fp - 1.07) <= 0.15 for fp in peaks), peaks
    assert f[0] <= 1.07 * 0.8  # the band of interest reaches below the bounce


def test_psd_marks_the_excitation_band_edge_and_the_fastener_passing(tmp_path):
    scenario = Scenario(distance_m=30.0, coupling="monolithic", statistics_from_m=5.0)
    run(scenario, tmp_path / "run", progress=False)
    ax = figures(tmp_path / "run")["wheel_rail_force"].axes[-1]
    labels = [line.get_label() for line in ax.get_lines()]
    v = scenario.speed_m_s
    assert f"excitation band edge v/λ_min = {v / 2.0:.4g} Hz" in labels
    assert f"fastener passing v/0.65 m = {v / 0.65:.4g} Hz" in labels
    assert ax.get_xlim()[1] == pytest.approx(2 * v / 0.65)  # twice the highest mark


def test_a_run_shorter_than_the_longest_wave_has_plots_and_says_why_a_psd_is_missing(tmp_path):
    """1.5 m keep less rail than the default spectrum's longest wave (the irregularity PSD's band
    is empty): the run completes with every plot, and the panel says why it has no PSD."""
    scenario = Scenario(distance_m=1.5, coupling="monolithic")
    run(scenario, tmp_path / "short", progress=False)
    assert (tmp_path / "short" / "summary.json").exists() and (tmp_path / "short" / "irregularity.png").exists()
    ax = figures(tmp_path / "short")["irregularity"].axes[-1]
    assert not ax.get_lines() and "no PSD" in ax.texts[0].get_text()


def test_fixed_point_plots_say_the_vehicle_stands(tmp_path):
    scenario = Scenario(duration_s=0.3, mode="fixed-point", coupling="monolithic", statistics_from_m=5.0)
    run(scenario, tmp_path / "fpe", progress=False)
    fig = figures(tmp_path / "fpe")["carbody_acceleration"]
    assert "standing" in fig.axes[0].get_xlabel() and UNIT.search(fig.axes[0].get_xlabel())
    labels = [line.get_label() for line in fig.axes[-1].get_lines()]
    assert not any("fastener" in label for label in labels)  # nothing passes fasteners at rest


def test_summary_has_per_wheel_forces_and_the_default_statistics_start(dip_run):
    scenario, summary, folder = dip_run
    for key in ("max", "min"):
        assert summary[f"wheel_rail_force_per_wheel_{key}_N"] == pytest.approx(
            summary[f"wheel_rail_force_{key}_N"] / 2, rel=1e-15)
    assert summary["static_wheel_load_N"] == pytest.approx(np.array(summary["static_wheelset_load_N"]) / 2)
    assert "per wheel" in summary["force_basis"]
    assert summary["statistics_from_m"] == pytest.approx(SETTLING_TIME_S * scenario.speed_m_s)
    assert summary["statistics_from_rule"].startswith("default")
    assert json.loads((folder / "summary.json").read_text()) == summary


@pytest.mark.parametrize("distance", [1000.0, 100.0, 0.5])
def test_default_statistics_start_leaves_the_car_body_transient_out_or_half_a_short_run(distance):
    s = Scenario(distance_m=distance)
    expected = 1.2 * 350 / 3.6 if distance > 2 * 1.2 * 350 / 3.6 else s.run_distance / 2  # whole steps
    assert s.statistics_start_m == pytest.approx(expected, rel=1e-12)
    assert Scenario(distance_m=distance, statistics_from_m=0.0).statistics_start_m == 0.0
    assert Scenario(duration_s=2.0, speed_m_s=0.0).statistics_start_m == 0.0  # nothing moves


def test_envelope_keeps_every_runs_extremes_in_order():
    """The thinned line holds the smallest and largest value of each run of points (so every
    peak a plot can show), in the original order, and passes short or NaN-ended series."""
    from orchestrator.results.plots import envelope

    rng = np.random.default_rng(2)
    x = np.arange(100_003.0)
    y = rng.normal(size=x.size)
    y[77_777] = 9.0  # a single-step peak
    y[-5:] = np.nan  # an unfinished record
    xe, ye = envelope(x, y, bins=500)
    assert xe.size <= 1000 and np.all(np.diff(xe) > 0)
    assert np.array_equal(ye, y[xe.astype(int)])
    size = -(-x.size // 500)
    for b in range(0, 500, 37):
        run = y[b * size:(b + 1) * size]
        inside = ye[(xe >= b * size) & (xe < (b + 1) * size)]
        assert np.nanmax(inside) == np.nanmax(run) and np.nanmin(inside) == np.nanmin(run)
    assert 9.0 in ye
    short = np.arange(10.0)
    assert envelope(short, short, bins=500)[1] is short


def test_force_is_drawn_per_wheel_and_the_psds_are_trimmed(dip_run):
    """The force trace is half the wheelset force of results.h5 (per wheel, said in the title);
    each PSD line has neither its edge bins nor repeated values (no staircase), and its y axis
    spans at most 6 decades below the peak (with the margins: a factor 6 more)."""
    import h5py

    _, _, folder = dip_run
    figs = figures(folder)
    with h5py.File(folder / "results.h5") as f:
        per_wheel_kN = f["force"][:, 0] / 2 / 1e3
    top = figs["wheel_rail_force"].axes[0]
    assert "per wheel" in top.get_title()
    assert top.get_lines()[0].get_ydata().max() == pytest.approx(per_wheel_kN.max(), rel=1e-12)
    for name, fig in figs.items():
        ax = fig.axes[-1]
        psd = ax.get_lines()[0].get_ydata()
        assert np.all(np.diff(psd) != 0), name
        low, high = ax.get_ylim()
        assert high / low <= 6 * 10**6 * (1 + 1e-9), name
        fig.draw_without_rendering()  # (tick labels are made at a draw)
        texts = [label.get_text() for label in ax.get_yticklabels() if label.get_text()]
        assert texts and all(re.fullmatch(r"10[⁻]?[⁰¹²³⁴⁵⁶⁷⁸⁹]+", text) for text in texts), (name, texts)
