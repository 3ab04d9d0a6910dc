"""Mutation check of the verification: plant one fault at a time in a temporary copy of the
sources and run the tests on that copy; every fault must be caught (a test fails).

    python benchmarks/mutation.py                 # every fault against the tests that should catch it
    python benchmarks/mutation.py --suite core    # every fault against the core subset of the suite
    python benchmarks/mutation.py --suite default # the whole default suite (-m 'not slow')
    python benchmarks/mutation.py --only mortar   # faults whose name contains 'mortar'
    python benchmarks/mutation.py --check         # only check that every fault can be planted

Each fault is a single textual change (old -> new, which must occur exactly once) in one source
file; the worktree itself is never changed. In the copy, a fault in C (.c, .h) rebuilds the
compiled extensions first (and the run stops if they do not build: the numpy paths would
hide the fault). pytest runs with -x in the copy (PYTHONPATH puts the copy first; FMUs are
built into a cache of this run). ``targeted`` (the default) runs each fault's own tests, the
ones that should catch it, then the `vtim validate --quick` cases it names, if any; faults
without their own tests run the core subset. The first failing test (or validate case) and the
time until it failed are printed as a table. Run it before each release of the verification
report; a fault that survives is a gap in the tests, unless it carries a written reason why it
cannot change a result (``reason`` beginning with "cannot matter"). Exit status 1 if a gap is
left, else 0.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COPIED = ("fmu_track", "fmu_vehicle", "orchestrator", "tests", "pyproject.toml", "setup.py")

# The core subset: the tests with independent references for the model's physics and values
# (no co-simulation runs), in the order that catches value faults first.
CORE = ["tests/test_parameters_pinned.py", "tests/test_vehicle_reference.py", "tests/test_layered_track.py",
        "tests/test_vehicle.py", "tests/test_track.py"]


@dataclass(frozen=True)
class Fault:
    name: str
    path: str
    old: str
    new: str
    tests: tuple = ()      # pytest arguments: the tests that should catch it (targeted suite)
    validate: tuple = ()   # `vtim validate --quick` cases to run after the tests, if they pass
    reason: str = ""       # for a fault the suite cannot see: why it cannot matter (CANNOT_MATTER …), or the gap it shows


CANNOT_MATTER = "cannot matter"  # how a reason that the fault cannot change a result begins (the rest are gaps)


FAULTS = [
    Fault("CA mortar stiffness +3 % in the assembly", "fmu_track/assembly.py",
          "K=elements.coupling(track.mortar_stiffness * cover)", "K=elements.coupling(1.03 * track.mortar_stiffness * cover)"),
    Fault("CA mortar damping +5 % in the assembly", "fmu_track/assembly.py",
          "C=elements.coupling(track.mortar_damping * cover)", "C=elements.coupling(1.05 * track.mortar_damping * cover)"),
    Fault("slab bending stiffness EI -3 %", "fmu_track/assembly.py",
          "k_slab = elements.beam_stiffness(track.slab_E * track.slab_I, le)",
          "k_slab = elements.beam_stiffness(0.97 * track.slab_E * track.slab_I, le)"),
    Fault("slab mass +3 %", "fmu_track/assembly.py",
          "add(slab_dofs, M=track.slab_mass * cover, K=k_slab)", "add(slab_dofs, M=1.03 * track.slab_mass * cover, K=k_slab)"),
    Fault("CSL mass +3 %", "fmu_track/assembly.py",
          "m_csl = elements.beam_mass(track.csl_mass, le)", "m_csl = elements.beam_mass(1.03 * track.csl_mass, le)"),
    Fault("subgrade damping +5 % in the assembly", "fmu_track/assembly.py",
          "C=track.subgrade_damping * full)", "C=1.05 * track.subgrade_damping * full)"),
    Fault("rail-pad damping +5 %", "fmu_track/assembly.py",
          "k_pad, c_pad = 2 * track.pad_stiffness, 2 * track.pad_damping",
          "k_pad, c_pad = 2 * track.pad_stiffness, 2.1 * track.pad_damping"),
    Fault("rail mass +3 %", "fmu_track/assembly.py",
          "EI_rail, m_rail = 2 * track.rail_E * track.rail_I, 2 * track.rail_mass",
          "EI_rail, m_rail = 2 * track.rail_E * track.rail_I, 2.06 * track.rail_mass"),
    Fault("joint shear stiffness k_ss +5 %", "fmu_track/assembly.py",
          "K=track.joint_stiffness * spring, C=track.joint_damping * spring",
          "K=1.05 * track.joint_stiffness * spring, C=track.joint_damping * spring"),
    Fault("joint damper c_ss +5 %", "fmu_track/assembly.py",
          "K=track.joint_stiffness * spring, C=track.joint_damping * spring",
          "K=track.joint_stiffness * spring, C=1.05 * track.joint_damping * spring"),
    Fault("P-STE: the joint gap removes no mortar or mass", "fmu_track/assembly.py",
          "half_gap = 0.5 * track.joint_gap if discontinuous else 0.0", "half_gap = 0.0"),
    Fault("contact load half an element ahead", "fmu_track/model.py",
          "scaled = (x - self.x0) * self._per_element  # position in element lengths",
          "scaled = (x - self.x0) * self._per_element + 0.5  # position in element lengths"),
    Fault("vehicle damping: primary damper of wheelset 4 +5 %", "fmu_vehicle/model.py",
          "c = np.array([p.c_s, p.c_s, p.c_p, p.c_p, p.c_p, p.c_p])",
          "c = np.array([p.c_s, p.c_s, p.c_p, p.c_p, p.c_p, 1.05 * p.c_p])"),
    Fault("vehicle: secondary damper at the rear bogie acts at -l_c/2", "fmu_vehicle/model.py",
          "[-1.0, +lc, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],  # secondary, rear bogie",
          "[-1.0, +lc / 2, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],  # secondary, rear bogie"),
    Fault("Table 2: k_s = 0.82 MN/m instead of 0.8", "fmu_vehicle/parameters.py",
          "k_s: float = _p(0.8e6,", "k_s: float = _p(0.82e6,"),
    Fault("Table 1: subgrade damping 93 instead of 90 kN·s/m²", "fmu_track/parameters.py",
          "subgrade_damping: float = _p(90e3,", "subgrade_damping: float = _p(93e3,"),
]

ORIGINAL = len(FAULTS)  # the faults above were written with the core subset; the ones below with their tests

K = "tests/test_kernels.py"
STUDY_HASH = "tests/test_study.py::test_every_scenario_key_and_value_changes_the_content_hash"
NAMED_FILES = "tests/test_study.py::test_every_named_file_changes_the_hash_by_content_not_by_path"
EXPORT_FULL = "tests/test_export.py::test_exported_systems_connect_every_signal_and_start_every_value_of_the_scenario"
DIAGNOSTICS = "tests/test_master.py::test_summary_diagnostics_are_those_of_the_histories_on_every_coupling_and_kernel_path"
LIBCOSIM = "tests/test_libcosim.py::test_osp_export_runs_in_libcosim_like_vtim_run"
RESUME = "tests/test_resume.py"
PREDICTION = "tests/test_contact_prediction.py"
FAULTS += [
    # -- C kernels: track, contact, rail lookup, vehicle, monolithic loop
    Fault("C track: history product drops the lower diagonals", "fmu_track/track_core.h",
          "out[i] += up + low;", "out[i] += up;", (K, "-k", "product or compiled_steps")),
    Fault("C track: generalised-α load of the step's start with the wrong sign", "fmu_track/track_core.h",
          "t->load_dofs, t->load_values, t->r, NULL);", "t->load_dofs, t->load_values, -t->r, NULL);", (K, "-k", "compiled_steps")),
    Fault("C track: predicted contact acceleration reads the velocity block", "fmu_track/track_core.h",
          "at[2] += w * Y[2 * n + dof];", "at[2] += w * Y[n + dof];",
          (K, "-k", "compiled_steps or fused_track or write_response")),
    Fault("C contact: Newton Jacobian with 1.0 for the 3/2 of the Hertz law", "fmu_track/contact_core.h",
          "J[i * n + k] = root[i] * (-1.5 * row[k])", "J[i * n + k] = root[i] * (-1.0 * row[k])", (K, "-k", "contact")),
    Fault("C contact: the irregularity added to the gap instead of subtracted", "fmu_track/contact_core.h",
          "double *work)\n{\n    double *gap = work, *coupling = gap + n;\n    for (index_t i = 0; i < n; ++i) {\n        gap[i] = ((wheel_z[i] + offset[i]) - rail_z[i]) - r[i];",
          "double *work)\n{\n    double *gap = work, *coupling = gap + n;\n    for (index_t i = 0; i < n; ++i) {\n        gap[i] = ((wheel_z[i] + offset[i]) - rail_z[i]) + r[i];",
          (K, "-k", "contact_step")),
    Fault("C contact: Newton starts from the last force, not the extrapolated one", "fmu_track/contact_core.h",
          "double *work)\n{\n    double *gap = work, *coupling = gap + n;\n    for (index_t i = 0; i < n; ++i) {\n        gap[i] = ((wheel_z[i] + offset[i]) - rail_z[i]) - r[i];\n        const double e = 2.0 * force[i] - force_before[i];",
          "double *work)\n{\n    double *gap = work, *coupling = gap + n;\n    for (index_t i = 0; i < n; ++i) {\n        gap[i] = ((wheel_z[i] + offset[i]) - rail_z[i]) - r[i];\n        const double e = force[i];",
          (K, "-k", "contact_step")),
    Fault("C contact, banded: Newton starts from the last force, not the extrapolated one", "fmu_track/contact_core.h",
          "const index_t w = 2 * b + 1;\n    double *gap = work, *coupling = gap + n;\n    for (index_t i = 0; i < n; ++i) {\n        gap[i] = ((wheel_z[i] + offset[i]) - rail_z[i]) - r[i];\n        const double e = 2.0 * force[i] - force_before[i];",
          "const index_t w = 2 * b + 1;\n    double *gap = work, *coupling = gap + n;\n    for (index_t i = 0; i < n; ++i) {\n        gap[i] = ((wheel_z[i] + offset[i]) - rail_z[i]) - r[i];\n        const double e = force[i];",
          (K, "-k", "banded_compliances")),
    Fault("C rail lookup: interpolation from the wrong node", "fmu_track/interp.h",
          "double value = slope * (x - xp[lo]) + fp[lo];", "double value = slope * (x - xp[lo + 1]) + fp[lo];",
          ("tests/test_irregularity.py::test_block_rail_compiled_lookup_is_numpy_interp_per_component_summed",)),
    Fault("C vehicle: the outputs' time-rate term dropped (wheel positions stand still)", "fmu_vehicle/affine.h",
          "out[i] = acc + (r ? c[i] + s * r[i] : c[i]);", "out[i] = acc + c[i];", (K, "-k", "vehicle_step")),
    Fault("C monolithic loop: vehicle outputs recorded at the step's start time", "orchestrator/coupling/_monolithic.c",
          "L->cst, L->t_vehicle + L->dt_vehicle, L->x_rate,", "L->cst, L->t_vehicle, L->x_rate,",
          ("tests/test_monolithic_loop.py",),
          reason="cannot matter: the loop records only carbody.az and carbody.z of the vehicle's outputs "
                 "(schemes.py, Monolithic), which have no time-rate term; the positions come from the "
                 "precomputed X"),
    Fault("C monolithic loop: the force before the last not kept", "orchestrator/coupling/_monolithic.c",
          "memcpy(L->force_before, L->force, n * sizeof(double));", ";", ("tests/test_monolithic_loop.py",)),
    # -- integrators and the window
    Fault("generalised-α: α_f = 1/(ρ∞ + 1) (Chung–Hulbert: ρ∞/(ρ∞ + 1))", "fmu_track/newmark.py",
          "alpha_f = rho_inf / (rho_inf + 1)", "alpha_f = 1 / (rho_inf + 1)",
          ("tests/test_track.py", "-k", "independent_sparse or fryba")),
    Fault("absorbing zones: linear instead of quadratic dashpot profile", "fmu_track/assembly.py",
          "c = c_end * np.clip(1.0 - distance / length, 0.0, None) ** 2", "c = c_end * np.clip(1.0 - distance / length, 0.0, None)",
          ("tests/test_rail_acceleration.py",)),
    # -- the FMU adapters
    Fault("track FMU with contact: the wheel's acceleration left out of its predicted motion",
          "fmu_track/vtim_track_contact_slave.py", "wheel_end = z + vz * dt + 0.5 * dt2 * az", "wheel_end = z + vz * dt",
          (LIBCOSIM,)),
    Fault("track FMU with contact: velocity correction 1/Δt instead of 2/Δt", "fmu_track/vtim_track_contact_slave.py",
          "vz = vz + (2.0 / dt) * change", "vz = vz + (1.0 / dt) * change", (PREDICTION, "-k", "python and parallel")),
    Fault("native track with contact: velocity correction 1/Δt instead of 2/Δt", "fmu_track/native/track_contact.c",
          "vj = vz[j] + (2.0 / dt) * change", "vj = vz[j] + (1.0 / dt) * change",
          (PREDICTION, "-k", "native and parallel")),
    Fault("track FMU with contact: the first step ignores speed", "fmu_track/vtim_track_contact_slave.py",
          "if self._stepped else x + self.speed * dt", "if self._stepped else x + 0.0 * dt",
          (PREDICTION, "-k", "predicts and python and parallel")),
    Fault("native track with contact: the first step ignores speed", "fmu_track/native/track_contact.c",
          ": x[j] + c->wheel_speed * dt;", ": x[j] + 0.0 * dt;",
          (PREDICTION, "-k", "predicts and native and parallel")),
    Fault("track FMU with contact: a restored state forgets whether the first step was made",
          "fmu_track/vtim_track_contact_slave.py", '            self._stepped = bool(state["stepped"])\n', "",
          ("tests/test_fmu_states.py", "-k", "before_the_first and python")),
    Fault("native track with contact: a restored state forgets whether the first step was made",
          "fmu_track/native/track_contact.c", "c->n = (index_t)s[1], c->stepped = s[2] != 0.0;",
          "c->n = (index_t)s[1];",
          ("tests/test_fmu_states.py", "-k", "before_the_first and native")),
    Fault("vtim export: the track with contact's speed left at 0", "orchestrator/contact_track.py",
          '"speed": scenario.vehicle_speed}', '"speed": 0.0}', (PREDICTION, "-k", "predicts and python and parallel")),
    Fault("track FMU with contact: spare contacts ride with the front wheelset", "fmu_track/vtim_track_contact_slave.py",
          "x_end[n:] = x_end[:n].min()", "x_end[n:] = x_end[:n].max()",
          ("tests/test_export.py::test_spare_contacts_ride_with_the_rear_wheelset_unloaded",)),
    Fault("track FMU: compliance outputs transposed", "fmu_track/vtim_track_slave.py",
          'self._register_output(f"{c}.compliance[{k + 1}]", j * n + k)',
          'self._register_output(f"{c}.compliance[{k + 1}]", k * n + j)', ("tests/test_track_fmu.py", "-k", "compliance"),
          reason="cannot matter: C_jk = S_j K_eff⁻¹ S_kᵀ is symmetric (K_eff is), so the transpose is the "
                 "same matrix"),
    # -- export, schemes, the automatic choice
    Fault("export: wheelset vz not connected", "orchestrator/interface.py",
          'CONTACT_TRACK_SIGNALS = ("x", "z", "vz", "az", "static_load")',
          'CONTACT_TRACK_SIGNALS = ("x", "z", "az", "static_load")', (EXPORT_FULL,)),
    Fault("export: the last compliance column of each wheelset not connected", "orchestrator/interface.py",
          '[f"wheelset[{i}].compliance[{k}]" for k in range(1, n + 1)]',
          '[f"wheelset[{i}].compliance[{k}]" for k in range(1, n)]', (EXPORT_FULL,)),
    Fault("export: the track's irregularity speed set to the vehicle speed", "orchestrator/contact_track.py",
          '"irregularity_speed": scenario.irregularity_speed,', '"irregularity_speed": scenario.vehicle_speed,',
          (EXPORT_FULL,)),
    Fault("export: vehicle parameters of the scenario not started", "orchestrator/export.py",
          'vehicle_start = {"speed": scenario.vehicle_speed, "x_start": scenario.x_start_m, **scenario.vehicle_parameters}',
          'vehicle_start = {"speed": scenario.vehicle_speed, "x_start": scenario.x_start_m}', (EXPORT_FULL,)),
    Fault("auto coupling: rollback preferred over feedthrough", "orchestrator/coupling/schemes.py",
          "PREFERRED = (Feedthrough, Rollback)", "PREFERRED = (Rollback, Feedthrough)",
          (DIAGNOSTICS, "-k", "auto and compiled")),
    Fault("contact-fmu: the vehicle gets the force of the step before", "orchestrator/coupling/schemes.py",
          'c.pair.accessors["veh_f"](force)', 'c.pair.accessors["veh_f"](c.force)',
          ("tests/test_contact_fmu_scheme.py", "-k", "python")),
    Fault("export fmu: the container's start values not set", "orchestrator/export.py",
          "container.add_start_value(files[simulator], variable, _typed(value)[1])", "pass",
          ("tests/test_export_fmu.py", "-k", "native")),
    # -- checkpoint and resume
    Fault("checkpoint: the force before the last not saved", "orchestrator/results/checkpoint.py",
          '_COUPLER_FIELDS = ("force", "force_before", "offset", "total_iterations", "t_end")',
          '_COUPLER_FIELDS = ("force", "offset", "total_iterations", "t_end")', (RESUME,)),
    Fault("resume: no throwaway step before the state is restored", "orchestrator/results/checkpoint.py",
          "    coupler.step(0, record=False)\n    for name, value in state", "    for name, value in state",
          (RESUME, "-k", "equilibrium")),
    # -- irregularity blocks, reconstruction, statistics
    Fault("rail blocks: every block's noise one sample later (the whole rail moved by dx)",
          "orchestrator/excitation/blocks.py",
          "first_noise = start - (m - 1 - m // 2)", "first_noise = start - (m - 1 - m // 2) + 1",
          ("tests/test_irregularity.py", "-k", "block or same_seed"),
          reason="cannot matter: every block moves alike, so the rail is the same sample moved by one dx "
                 "(no seam; the spectrum, the RMS and the same-seed rules hold)"),
    Fault("record reconstruction: the samples not kept exactly", "orchestrator/excitation/profiles.py",
          "    fine[::q] = r  # the samples themselves", "    # fine[::q] = r  # the samples themselves",
          ("tests/test_irregularity.py", "-k", "reconstructed or band_limited")),
    Fault("statistics: Sperling's Nyquist line doubled", "orchestrator/results/statistics.py",
          "amp[-1] *= 0.5", "amp[-1] *= 1.0", ("tests/test_statistics.py",),
          reason="cannot matter for a run: the Nyquist line is inside Sperling's 0.5–40 Hz band only when "
                 "the record is sampled at 80 Hz or less (output every 12.5 ms or more)"),
    Fault("statistics: PDF bin centres at the left edges", "orchestrator/results/statistics.py",
          "return 0.5 * (edges[:-1] + edges[1:]), density", "return edges[:-1], density", ("tests/test_statistics.py",)),
    Fault("summary: per-wheel force = the wheelset's", "orchestrator/results/summary.py",
          '"wheel_rail_force_per_wheel_max_N": stats.f_max / WHEELS_PER_WHEELSET,',
          '"wheel_rail_force_per_wheel_max_N": stats.f_max,', (DIAGNOSTICS, "-k", "monolithic and compiled")),
    Fault("summary: rail displacement maximum over the preliminary stage too", "orchestrator/results/writer.py",
          '            block = {name: values[kept] for name, values in block.items()}\n',
          '            block = {name: (values if name == "rail_z" else values[kept]) for name, values in block.items()}\n',
          (DIAGNOSTICS, "-k", "monolithic and compiled")),
    # -- the study engine: spec, hash, table, resume; the CLI's exit paths
    Fault("study hash: an FMU named by path hashed by its name, not its content", "orchestrator/study/engine.py",
          'for section, key in (("vehicle", "model"), ("track", "fmu")):', 'for section, key in (("vehicle", "model"),):',
          (NAMED_FILES,)),
    Fault("study hash: a named file hashed by its path", "orchestrator/study/engine.py",
          'scenario[section][key] = "sha256:" + hashlib.sha256(path.read_bytes()).hexdigest()',
          'scenario[section][key] = "sha256:" + hashlib.sha256(str(path).encode()).hexdigest()', (NAMED_FILES,)),
    Fault("study hash: a number's last digits lost", "orchestrator/study/engine.py",
          "text = json.dumps(scenario, sort_keys=True, default=repr)",
          "text = json.dumps(json.loads(json.dumps(scenario, default=repr), parse_float=lambda v: round(float(v), 12)), sort_keys=True)",
          (STUDY_HASH,)),
    Fault("study resume: a failed case counts as complete", "orchestrator/study/engine.py",
          'or record.get("status") != "ok" or record.get("id") != folder.name):',
          'or record.get("id") != folder.name):', ("tests/test_study.py", "-k", "complete")),
    Fault("study spec: a { start, stop, num } range one short at the end", "orchestrator/study/spec.py",
          "return [start + (stop - start) * k / (num - 1) for k in range(num)]",
          "return [start + (stop - start) * k / num for k in range(num)]", ("tests/test_study.py", "-k", "expand")),
    Fault("study table: the ensemble's 5 % quantile is the 10 %", "orchestrator/study/table.py",
          '"p05": float(np.percentile(v, 5))', '"p05": float(np.percentile(v, 10))',
          ("tests/test_study.py", "-k", "ensemble_band")),
    Fault("CLI: bad input exits 1 instead of 2", "orchestrator/cli.py",
          "    if isinstance(exc, ValueError):  # InputError and its family, and the checks of the libraries\n        return 2,",
          "    if isinstance(exc, ValueError):  # InputError and its family, and the checks of the libraries\n        return 1,",
          ("tests/test_master.py", "-k", "bad_input")),
    Fault("CLI: an interrupted study exits 1 instead of 130", "orchestrator/study/cli.py",
          "\"continue with --resume\", file=sys.stderr)\n        return 128 + signum",
          "\"continue with --resume\", file=sys.stderr)\n        return 1",
          ("tests/test_study.py::test_interrupted_study_resumes_with_only_the_missing_cases",)),
    # -- the whole coupled system (the second method): the contact law's constant
    Fault("Hertz: Zhai's constant 4.75e-8 for 4.57e-8 (two digits swapped)", "fmu_track/contact.py",
          "return (4.57e-8 * self.wheel_radius**-0.149) ** -1.5", "return (4.75e-8 * self.wheel_radius**-0.149) ** -1.5",
          ("tests/test_validate.py", "-k", "coupled_frequency")),
]


def copy_sources(dest: Path) -> None:
    for name in COPIED:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(src, dest / name)


def plant(root: Path, fault: Fault) -> None:
    path = root / fault.path
    text = path.read_text()
    count = text.count(fault.old)
    if count != 1:
        raise SystemExit(f"fault {fault.name!r}: {fault.old!r} occurs {count} times in {fault.path} (need 1)")
    path.write_text(text.replace(fault.old, fault.new))


def _env(root: Path, cache: Path) -> dict:
    return {**os.environ, "PYTHONPATH": str(root), "VTIM_CACHE": str(cache), "PYTHONDONTWRITEBYTECODE": "1"}


def rebuild_extensions(root: Path) -> None:
    """Compile the C extensions of the copy again (they are optional in setup.py: a build that
    fails would leave the numpy paths in place and hide a C fault, so that stops the run)."""
    setup = root / "setup.py"  # -O0: the same results (no fast-math, no contraction), compiled in a fraction of the time
    setup.write_text(setup.read_text().replace('"-O3"', '"-O0"'))
    proc = subprocess.run([sys.executable, "setup.py", "build_ext", "--inplace", "--force", "-q"], cwd=root,
                          capture_output=True, text=True)
    if proc.returncode != 0 or "failed" in proc.stderr.lower() or " error" in proc.stderr.lower():
        raise SystemExit(f"the C extensions of {root} do not build:\n{proc.stderr[-2000:]}")


def run_tests(root: Path, tests: list[str], cache: Path, timeout: float) -> tuple[str | None, float, str]:
    """(first failing test or None, seconds, last output line) of pytest -x in ``root``."""
    started = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests],
                          cwd=root, env=_env(root, cache), capture_output=True, text=True, timeout=timeout)
    elapsed = time.perf_counter() - started
    failed = re.findall(r"^(?:FAILED|ERROR) (.+?)(?: - .*)?$", proc.stdout, flags=re.M)  # (ids may hold spaces)
    last = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else proc.stderr.strip()[-200:]
    if not failed and proc.returncode not in (0, 5):  # e.g. a crash at collection
        failed = [f"pytest exit {proc.returncode}: {last}"]
    return (failed[0] if failed else None), elapsed, last


def run_validate(root: Path, cases: tuple, cache: Path, timeout: float) -> tuple[str | None, float]:
    """(the first `vtim validate --quick` case that failed, or None; seconds)."""
    started = time.perf_counter()
    argv = [sys.executable, "-m", "orchestrator.cli", "validate", "--quick", "--out", str(root / "validate-runs")]
    for case in cases:
        argv += ["--case", case]
    proc = subprocess.run(argv, cwd=root, env=_env(root, cache), capture_output=True, text=True, timeout=timeout)
    failed = re.findall(r"^\[(\S+)\] (?:FAIL|ERROR)", proc.stdout, flags=re.M)
    caught = None if proc.returncode == 0 else f"vtim validate --quick: {failed[0] if failed else 'exit %d' % proc.returncode}"
    return caught, time.perf_counter() - started


def catch(root: Path, fault: Fault, suite: str, cache: Path, timeout: float) -> tuple[str | None, float]:
    """What caught ``fault`` planted in ``root`` (None: it survived) and the seconds it took."""
    tests = list(fault.tests) if suite == "targeted" and fault.tests else (CORE if suite in ("core", "targeted") else [])
    failed, seconds, _ = run_tests(root, tests, cache, timeout)
    if failed is None and suite == "targeted" and fault.validate:
        failed, more = run_validate(root, fault.validate, cache, timeout)
        seconds += more
    return failed, seconds


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--suite", choices=("targeted", "core", "default"), default="targeted",
                        help="targeted: each fault's own tests (%(default)s); core: the reference tests; "
                             "default: the whole default suite")
    parser.add_argument("--new", action="store_true", help="only the faults added with their own tests (issue 29)")
    parser.add_argument("--check", action="store_true", help="only plant every fault once (each must apply)")
    parser.add_argument("--only", default="", help="run only faults whose name contains this")
    parser.add_argument("--timeout", type=float, default=1800.0, help="per fault, seconds")
    args = parser.parse_args(argv)
    faults = [f for f in (FAULTS[ORIGINAL:] if args.new else FAULTS) if args.only.lower() in f.name.lower()]
    if args.check:
        for fault in faults:
            text = (ROOT / fault.path).read_text()
            if text.count(fault.old) != 1:
                raise SystemExit(f"fault {fault.name!r}: {fault.old!r} occurs {text.count(fault.old)} times in {fault.path}")
        new = sum(1 for fault in faults if fault in FAULTS[ORIGINAL:])
        print(f"{len(faults)} faults, each applies once ({new} of them new)")
        return 0
    with tempfile.TemporaryDirectory(prefix="vtim_mutation_") as tmp:
        tmp = Path(tmp)
        cache = tmp / "fmu-cache"
        rows = []
        for k, fault in enumerate(faults):
            root = tmp / f"fault-{k}"
            copy_sources(root)
            plant(root, fault)
            if fault.path.endswith((".c", ".h")):
                rebuild_extensions(root)
            failed, seconds = catch(root, fault, args.suite, cache, args.timeout)
            rows.append((fault.name, failed or ("SURVIVED: " + fault.reason if fault.reason else "SURVIVED"), seconds))
            print(f"  {fault.name}: {failed or 'SURVIVED'} ({seconds:.1f} s)", flush=True)
            shutil.rmtree(root)
    print(f"\n| planted fault | what caught it ({args.suite} suite, pytest -x) | time to fail |")
    print("|---|---|---|")
    for name, test, seconds in rows:
        print(f"| {name} | `{test}` | {seconds:.1f} s |")
    survived = [r for r in rows if r[1].startswith("SURVIVED")]
    gaps = [r[0] for r in survived if not r[1].startswith(f"SURVIVED: {CANNOT_MATTER}")]
    print(f"\n{len(rows) - len(survived)} of {len(rows)} faults caught; {len(survived) - len(gaps)} survive with a "
          f"written reason why they cannot matter" + (f"; gaps in the tests: {gaps}" if gaps else "; no gaps"))
    return 1 if gaps else 0


if __name__ == "__main__":
    sys.exit(main())
