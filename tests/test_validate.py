"""``vtim validate``: the table and report, exit status on failure, and the quick set end to end."""
import argparse
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np
import pytest

from orchestrator.verification import cli, experiments as vc, registry, report


def _args(tmp_path, **extra):
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")
    cli.register(sub)
    argv = ["validate", "--out", str(tmp_path / "out"), "--report", str(tmp_path / "doc" / "report.md")]
    for key, value in extra.items():
        argv += [f"--{key}"] + ([] if value is True else [str(value)])
    return parser.parse_args(argv)


def _fake_case(key, error, tolerance, raises=False):
    def run(sizes, tol, ctx):
        if raises:
            raise RuntimeError("the model blew up")
        fig, ax = report._figure()
        ax.plot([0, 1], [0, sizes["n"]])
        return report.Outcome([report.Check("a | b", "ref 1", "got 2", error, tol["t"])], [report._save(fig, ctx, key)], ["a note"])

    return report.Case(key, f"Title {key}", "What it checks.", run, {"t": tolerance}, {"n": 1}, {"n": 2})


def test_check_passes_within_tolerance_only():
    assert report.Check("l", "r", "o", 0.01, 0.01).passed
    assert not report.Check("l", "r", "o", 0.0100001, 0.01).passed
    assert not report.Check("l", "r", "o", float("nan"), 0.01).passed
    assert not report.Check("l", "r", "o", 1e-12, 0.0).passed


def test_error_formatting():
    assert report.fmt_error(0.005) == "0.5 %"
    assert report.fmt_error(0.0) == "0"
    assert report.fmt_error(3e-10) == "3.0e-10"
    assert report.fmt_error(float("inf")) == "inf"


def test_table_and_report_list_every_check_with_figures_relative_to_the_report(tmp_path):
    ctx = report.Context(tmp_path / "doc" / "figures" / "report", tmp_path / "runs", quick=True)
    cases = [_fake_case("good", 0.001, 0.01), _fake_case("bad", 0.02, 0.01), _fake_case("broken", 0, 1, raises=True)]
    results = cli.run_cases(cases, ctx, log=lambda s: None)
    assert [r.passed for r in results] == [True, False, False]
    assert results[0].sizes == {"n": 1}  # quick sizes
    text = report.text_table(results)
    lines = text.splitlines()
    assert lines[0].split() == list(report.COLUMNS)
    assert "pass" in lines[2] and "0.1 %" in lines[2] and "≤ 1 %" in lines[2]
    assert lines[3].rstrip().endswith("FAIL")
    assert "broken" in lines[4] and "the model blew up" in lines[4] and lines[4].rstrip().endswith("FAIL")
    report_path = tmp_path / "doc" / "report.md"
    md = report.markdown_report(results, quick=True, report_path=report_path, total_seconds=1.0, command="vtim validate",
                           commit="abc1234")
    assert "**1 of 3 cases pass.**" in md and "commit abc1234," in md
    assert "a \\| b" in md  # pipes in cells are escaped
    assert md.count("**FAIL**") == 2
    assert "![good](figures/report/good.png)" in md
    assert (tmp_path / "doc" / "figures" / "report" / "good.png").stat().st_size > 1000
    assert "RuntimeError: the model blew up" in md


def test_main_returns_1_when_a_case_fails_and_0_when_all_pass(tmp_path):
    boef = cli.select(["track-boef"])[0]
    assert cli.main(_args(tmp_path / "a", quick=True), cases=[boef]) == 0
    report = (tmp_path / "a" / "doc" / "report.md").read_text()
    assert "**1 of 1 cases pass.**" in report and "quick" in report
    impossible = replace(boef, tolerances={"deflection": 0.0})
    assert cli.main(_args(tmp_path / "b", quick=True), cases=[impossible]) == 1
    assert "**FAIL**" in (tmp_path / "b" / "doc" / "report.md").read_text()


def test_report_names_the_commit_as_it_was_before_the_cases_wrote_their_figures(tmp_path, monkeypatch):
    """The report's figures may be tracked files (docs/figures/...): once written, the tree
    looks changed, but the report was computed from the commit as it stood at the start."""
    stamps = iter(["abc1234", "abc1234 (with uncommitted changes)"])
    monkeypatch.setattr(cli, "git_commit", lambda: next(stamps))
    assert cli.main(_args(tmp_path), cases=[_fake_case("good", 0.001, 0.01)]) == 0
    assert "commit abc1234," in (tmp_path / "doc" / "report.md").read_text()
    assert '"commit": "abc1234"' in (tmp_path / "out" / "results.json").read_text()


def test_runs_combine_into_one_report_with_the_figures_next_to_it(tmp_path):
    cases = [_fake_case("first", 0.001, 0.01), _fake_case("second", 0.5, 0.01)]
    assert cli.main(_args(tmp_path / "a", case="first"), cases=cases) == 0
    assert cli.main(_args(tmp_path / "b", case="second", set="second.n=5"), cases=cases) == 1
    second = (tmp_path / "b" / "out" / "results.json").read_text()
    assert '"n": 5' in second  # the override is what ran, and it is recorded
    parser = argparse.ArgumentParser()
    cli.register(parser.add_subparsers(dest="command"))
    report = tmp_path / "c" / "combined.md"
    args = parser.parse_args(["validate", "--combine", str(tmp_path / "b" / "out"), str(tmp_path / "a" / "out"),
                              "--report", str(report)])
    assert cli.main(args, cases=cases) == 1
    md = report.read_text()
    assert md.index("## Title first") < md.index("## Title second")  # registry order
    assert "**1 of 2 cases pass.**" in md
    assert (report.parent / "figures" / "combined" / "second.png").exists()
    assert "](figures/combined/first.png)" in md


def test_bad_size_override_is_refused():
    with pytest.raises(ValueError, match="expected CASE.SIZE=VALUE"):
        cli.parse_overrides(["ccm-fpe.nonsense=3"], registry.CASES)
    assert cli.parse_overrides(["ccm-fpe.distance_m=3000"], registry.CASES) == {"ccm-fpe": {"distance_m": 3000}}


def test_unknown_case_name_is_refused():
    with pytest.raises(ValueError, match="unknown case 'nope'"):
        cli.select(["nope"])


def test_every_case_has_quick_and_full_sizes_with_the_same_keys_and_tolerances():
    keys = [c.key for c in registry.CASES]
    assert len(set(keys)) == len(keys)
    for case in registry.CASES:
        assert set(case.quick) == set(case.full), case.key
        assert case.tolerances and all(t >= 0 for t in case.tolerances.values()), case.key


# The quick cases that need no FMU and take seconds run in the default suite, in this process;
# the plots' reference curves are thinned to keep them fast.
FAST_CASES = {"track-boef": {}, "track-fryba": {}, "vehicle-frequency": {}, "load-position": {},
              "slab-joint": {}, "layered-track": {"line_points": 2, "curve_points": 2}}


def test_fast_quick_cases_pass_with_tolerances_a_few_times_the_error_achieved(tmp_path):
    """Each passes, and within each case every tolerance is at most 20 times the largest error
    its checks achieve: a tolerance loosened far beyond the error fails here (track-boef's 2 %
    against 1.1 % is the pads' discreteness itself, not an error)."""
    ctx = report.Context(tmp_path / "figures", tmp_path / "runs", quick=True)
    results = cli.run_cases(cli.select(list(FAST_CASES)), ctx, log=lambda s: None, overrides=FAST_CASES)
    for r in results:
        assert r.passed, (r.case.key, r.error, [(c.label, c.error, c.tolerance) for c in r.outcome.checks])
        worst = {}
        for c in r.outcome.checks:
            worst[c.tolerance] = max(worst.get(c.tolerance, 0.0), c.error)
        for tolerance, error in worst.items():
            assert tolerance <= 20 * error, (r.case.key, tolerance, error)
        assert all(f.stat().st_size > 1000 for f in r.outcome.figures), r.case.key


def test_coupled_frequency_case_at_the_p2_resonance_converges_to_the_frequency_domain(tmp_path):
    """The whole coupled system (car, track, Hertz contact) stepped in time against its
    frequency-domain solution at 60 Hz (P2): error within the case's tolerance, falling as
    Δt² (order within its tolerance of 2), the Richardson limit within its tolerance; the
    comparison tolerances within 20 times what is achieved."""
    sizes = {"frequencies_Hz": (60.0,), "steps_per_period": (32, 64), "fit_periods": 10, "curve_points": 4}
    ctx = report.Context(tmp_path / "figures", tmp_path / "runs", quick=True)
    (result,) = cli.run_cases(cli.select(["coupled-frequency"]), ctx, log=lambda s: None,
                              overrides={"coupled-frequency": sizes})
    checks = result.outcome.checks
    assert result.passed, [(c.label, c.error, c.tolerance) for c in checks]
    force, order, limit = checks
    assert 1e-3 < force.error and force.tolerance <= 20 * force.error     # the Δt error itself, seen
    assert limit.tolerance <= 20 * limit.error
    assert float(order.obtained) == pytest.approx(2.0, abs=0.02)


def test_chinese_octave_targets_add_up_to_the_band_rms():
    """The closed-form power-law integral against MODEL.md's 1.22 mm and a numerical quadrature."""
    from scipy.integrate import quad

    total = vc.chinese_octave_targets([(0.005, 0.5)])[0]
    assert np.sqrt(total) == pytest.approx(1.22e-3, rel=0.005)
    parts = vc.chinese_octave_targets(vc.octaves(0.005, 0.5))
    assert parts.sum() == pytest.approx(total, rel=1e-12)
    piece = vc.CHINA_PIECES[2]
    numeric = quad(lambda n: piece[2] / n ** piece[3], 0.05, 0.1)[0] * 1e-6
    assert vc.chinese_octave_targets([(0.05, 0.1)])[0] == pytest.approx(numeric, rel=1e-9)


def test_harmonic_amplitudes_of_a_periodic_signal_over_whole_periods():
    periods, per_period = 3, 670
    t = np.arange(periods * per_period) / per_period  # in periods
    harmonics = 1.5 * np.cos(2 * np.pi * t + 0.3) + 0.04 * np.sin(2 * np.pi * 10 * t)
    slower = 0.7 * np.sin(2 * np.pi * t / periods)  # one cycle over the window: not a harmonic
    amplitude = vc.harmonic_amplitudes(np.column_stack([0.2 + harmonics + slower, -harmonics]), periods)
    assert amplitude[[0, 9], 0] == pytest.approx([1.5, 0.04], abs=1e-12)
    assert np.allclose(amplitude[:, 1], amplitude[:, 0], atol=1e-12)
    assert np.max(np.delete(amplitude[:, 0], [0, 9])) < 1e-12


# Cases of the quick set that fail today, with why (found by `vtim validate`, reported on the
# issue); the strict xfail below turns red once one is fixed, so the entry is then removed.
KNOWN_FAILING: dict = {}


def _validate(tmp_path, cases):
    argv = [sys.executable, "-m", "orchestrator.cli", "validate", "--quick", "--out", str(tmp_path / "o")]
    for name in cases:
        argv += ["--case", name]
    started = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=900)
    return proc, time.perf_counter() - started


@pytest.mark.slow  # about 2 min on an idle 2-core machine, 5 min when it is shared
def test_quick_set_exits_0_from_the_command_line(tmp_path):
    """Every quick case but the known failures, end to end through the command (FMUs in the
    subprocess, which leaves with os._exit)."""
    cases = [c.key for c in registry.CASES if c.key not in KNOWN_FAILING]
    proc, elapsed = _validate(tmp_path, cases)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "FAIL" not in proc.stdout
    assert (tmp_path / "o" / "verification.md").exists()
    print(f"vtim validate --quick ({len(cases)} cases) took {elapsed:.0f} s")


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(KNOWN_FAILING))
def test_known_failing_quick_case(tmp_path, case):
    proc, _ = _validate(tmp_path, [case])
    if proc.returncode == 1 and "(case did not run)" not in proc.stdout:
        pytest.xfail(KNOWN_FAILING[case])  # fails its tolerance, as reported
    assert proc.returncode != 0, f"{case} passes now: remove it from KNOWN_FAILING"
    pytest.fail(f"{case} did not fail as known (exit {proc.returncode}): {proc.stdout[-2000:]}{proc.stderr[-2000:]}")


def test_scenario_toml_round_trips(tmp_path):
    """The parallel runs go through `vtim run SCEN.toml`: the file must give the same scenario."""
    from orchestrator.scenario import describe, from_toml

    scenario = vc.coupled_scenario(distance_m=1234.5, coupling="monolithic", mode="fixed-point", output_every=10,
                                   track_parameters={"cyclic": False, "fixed_track_length": 400.0},
                                   irregularity={"type": "harmonic", "amplitude_m": 1e-3, "wavelength_m": 20.0})
    path = tmp_path / "s.toml"
    path.write_text(vc.scenario_toml(scenario))
    assert describe(from_toml(path)) == describe(scenario)
