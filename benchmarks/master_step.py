"""Cost of one coupled step of `vtim run`'s loop, this tree beside a baseline commit in the same
run (issue 16): µs/step of the co-simulated feedthrough loop (car FMU + track FMU through fmpy)
and of the monolithic loop, with the results writer, and where a step's time goes.

    python benchmarks/master_step.py [--steps 3000] [--baseline 30559ca] [--every 1 10] [--instructions 500]

Each measurement is a child process running the loop of :func:`orchestrator.run.run` on the
default scenario (car, Δt = 0.1 ms, 350 km/h, Chinese ballastless spectrum; from x = 50 m, where
the four wheelsets are on the rail's first generated block, as over nearly all of a long run)
for ``--warmup`` steps, then timing ``--steps`` more, recording every ``--every``-th step, in
``Coupler.advance`` calls of 250 steps as the run loop makes them (monolithic: the compiled loop;
a baseline without ``advance``, and the breakdown, step by step). The
baseline runs from a detached `git worktree` with its compiled kernels built in place and its
own FMU cache. Reported: the mean wall time per step, that of the fastest chunk of 250 steps and
the CPU time per step (on a shared machine the fastest chunk is the least disturbed figure);
whether the recorded steps' forces agree bit for bit between feedthrough and monolithic, and
with the baseline's. The breakdown is a second child with timers around the track model's methods
(the track kernel), the vehicle model's, the contact Newton, the irregularity lookup and the
results writer (a timer costs ≈ 0.2 µs); "the rest" is the master's own Python, the FMI calls
and the FMU adapters. ``--instructions N`` also counts the instructions per step under valgrind
(cachegrind, by the difference of a run of 100 and of 100 + N steps, N ≤ 500 with the default
warm-up): a figure a busy machine does not disturb.
"""
from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CHUNK = 250  # steps timed together; the fastest chunk is reported beside the mean
CATEGORIES = ("track model", "vehicle model", "contact Newton", "irregularity", "results writer")


# -- the child: one loop ---------------------------------------------------------------------------
def _timers(coupler, writer, totals: dict) -> None:
    """Wrap the callables of each category with a timer adding to ``totals`` (outermost call only)."""
    import fmu_track.model as track_model
    import fmu_vehicle.model as vehicle_model
    try:
        import orchestrator.coupling.driver as coupling_module
        import orchestrator.coupling.schemes as schemes_module
    except ImportError:  # a baseline from before the layout of issue 23
        import orchestrator.coupling as coupling_module
        import orchestrator.schemes as schemes_module

    active = dict.fromkeys(CATEGORIES, False)
    clock = time.perf_counter

    def timed(category, fn):
        def wrapper(*args, **kwargs):
            if active[category]:
                return fn(*args, **kwargs)
            active[category] = True
            start = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                totals[category] += clock() - start
                active[category] = False
        return wrapper

    for name in ("predict", "commit_and_predict", "commit", "rail_z", "rail_response", "contact_response"):
        setattr(track_model.SlabTrack, name, timed("track model", getattr(track_model.SlabTrack, name)))
    for cls in (vehicle_model.LinearVehicle,):
        for name in ("predict", "commit", "output_vector", "outputs", "wheelset_z", "wheelset_x"):
            setattr(cls, name, timed("vehicle model", getattr(cls, name)))
        prop = cls.compliance
        cls.compliance = property(timed("vehicle model", prop.fget))
    for module in (coupling_module, schemes_module):  # where the step calls it (the baseline: schemes)
        if hasattr(module, "solve_contact"):
            module.solve_contact = timed("contact Newton", module.solve_contact)
    irregularity = coupler.irregularity
    irregularity_at = irregularity.at
    coupler.irregularity = type("Timed", (), {"at": staticmethod(timed("irregularity", irregularity_at))})()
    writer.add = timed("results writer", writer.add)


def child(coupling: str, steps: int, warmup: int, every: int, breakdown: bool, profile: bool = False,
          cars: int = 0, fmus: str = "python") -> dict:
    """The loop measured in this process; ``cars``: the built-in train of that many cars instead
    of the car (benchmarks/train_scaling.py), from x = 50 m plus the train's length; ``fmus``:
    ``native`` for the native FMUs (the compiled feedthrough loop unless VTIM_FMI_LOOP=0)."""
    import numpy as np

    import fmu_track.model  # noqa: F401  (the FMUs share these modules: imported before they start)
    import fmu_vehicle.model  # noqa: F401
    from orchestrator import run as run_module
    from orchestrator.scenario import Scenario, check_before_run
    try:
        from orchestrator.coupling.driver import Coupler, open_pair
        from orchestrator.results.writer import ResultWriter
    except ImportError:  # a baseline from before the layout of issue 23
        from orchestrator.coupling import Coupler, open_pair
        from orchestrator.results import ResultWriter

    total = warmup + steps
    # from x = 50 m: all four wheelsets on the rail's first block, as over nearly all of a long run
    vehicle = {"vehicle": "train", "vehicle_build": {"n_cars": cars}} if cars else {}
    scenario = Scenario(coupling=coupling, distance_m=(total + 1) * 1e-4 * 350 / 3.6, plots=False, output_every=every,
                        x_start_m=50.0 + 25.0 * max(cars - 1, 0), **vehicle)
    hertz = scenario.hertz()
    pair = cores = None
    if coupling == "monolithic":
        cores, _ = run_module._monolithic_cores(scenario)
        x0 = cores[0].wheelset_x(0.0)
    else:
        kind = () if fmus == "python" else (fmus,)  # (a baseline's resolve_fmu may not know kinds)
        pair = open_pair(run_module.resolve_fmu(scenario.vehicle, scenario.vehicle_build, *kind),
                         run_module.resolve_fmu("track", run_module.track_options(scenario), *kind),
                         speed=scenario.vehicle_speed, x_start=scenario.x_start_m, scheme=coupling,
                         vehicle_parameters={}, track_parameters={})
        x0 = pair.accessors["veh_step"]()["x"]
    irregularity = check_before_run(scenario, behind_m=run_module.profile_behind_m(x0), rear_x=float(min(x0)))
    coupler = Coupler(coupling, hertz, irregularity, scenario.dt_s, pair=pair, cores=cores)
    folder = Path(tempfile.mkdtemp(prefix="vtim-step-"))
    writer = ResultWriter(folder / "results.h5", coupler.n, {})
    totals = dict.fromkeys(CATEGORIES, 0.0)
    if breakdown:
        _timers(coupler, writer, totals)
    recorded = []  # the recorded steps' forces (their hash: ft == mono, and against the baseline)

    def keep(data):
        writer.add(data)
        recorded.append(np.array(data.force))

    def make(first: int, count: int, sink) -> None:
        """Steps first … first + count − 1 as the run loop makes them: in one Coupler.advance
        (monolithic: the compiled loop) where this vtim has it, else (older commits, and the
        breakdown, whose timers see only Python calls) one Coupler.step each."""
        if hasattr(coupler, "advance") and not breakdown:
            ends = np.arange(first + 1, first + count + 1)
            coupler.advance(first, count, ends % every == 0, sink)
            return
        for k in range(first, first + count):
            data = coupler.step(k, record=(k + 1) % every == 0)
            if data is not None:
                sink(data)

    make(0, warmup, writer.add)
    for value in totals:
        totals[value] = 0.0
    profiler = None
    if profile:
        import cProfile

        profiler = cProfile.Profile()
        profiler.enable()
    chunks = []  # wall time at the start of each chunk of CHUNK steps: the fastest chunk tells the cost
    start, cpu = time.perf_counter(), time.process_time()  # CPU time: what a loaded machine disturbs least
    for k in range(warmup, total, CHUNK):
        chunks.append(time.perf_counter())
        make(k, min(CHUNK, total - k), keep)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    full = np.diff(chunks + [start + wall])[: steps // CHUNK]
    if not full.size:  # fewer steps than a chunk (the instruction counts' short runs)
        full = np.array([wall * CHUNK / steps])
    if profiler is not None:
        import pstats

        profiler.disable()
        pstats.Stats(profiler, stream=sys.stderr).sort_stats("tottime").print_stats(45)
    writer.close(True)
    if pair is not None:
        pair.free()
    import resource

    return {"us_per_step": wall / steps * 1e6, "best_us_per_step": float(full.min()) / CHUNK * 1e6,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "cpu_us_per_step": cpu / steps * 1e6, "breakdown": {k: v / steps * 1e6 for k, v in totals.items()},
            "forces": hashlib.sha256(np.array(recorded).tobytes()).hexdigest(), "module": str(Path(run_module.__file__).parent)}


# -- the parent ------------------------------------------------------------------------------------
@contextlib.contextmanager
def built_baseline(commit: str):
    """run_distance's `git worktree` of ``commit``, with its C kernels built in place (if it has
    any), and its FMU cache."""
    from run_distance import baseline_tree

    with baseline_tree(commit) as (tree, env):
        setup = tree / "setup.py"
        if setup.exists() and "ext_modules" in setup.read_text():
            subprocess.run([sys.executable, "setup.py", "-q", "build_ext", "--inplace"], cwd=tree, check=True,
                           capture_output=True)
        yield tree, Path(env["VTIM_CACHE"])


def measure(tree: Path, cache: Path | None, coupling: str, args, every: int, breakdown: bool = False,
            steps: int | None = None, valgrind: bool = False) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "OPENBLAS_NUM_THREADS": "1"}
    if valgrind:  # one hash seed for every count: the interpreter's dict probes vary with it by ±1 %
        env["PYTHONHASHSEED"] = "0"
    if cache is not None:
        env["VTIM_CACHE"] = str(cache)
    prefix = ["valgrind", "--tool=cachegrind", "--cache-sim=no", "--cachegrind-out-file=/dev/null"] if valgrind else []
    proc = subprocess.run(prefix + [sys.executable, __file__, "--child", coupling, "--steps", str(steps or args.steps),
                                    "--warmup", str(args.warmup), "--every", str(every),
                                    "--cars", str(getattr(args, "cars", 0)), "--fmus", getattr(args, "fmus", "python")]
                          + (["--breakdown"] if breakdown else []), cwd=tree, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{coupling} in {tree} failed ({proc.returncode}): {proc.stderr.strip()[-800:]}")
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    if Path(result["module"]).resolve() != (tree / "orchestrator").resolve():
        raise RuntimeError(f"the child ran {result['module']}, not {tree}")
    if valgrind:  # "==pid== I   refs:      1,234,567"
        line = next(line for line in proc.stderr.splitlines() if "I   refs" in line or "I refs" in line)
        result["instructions"] = int(line.split(":")[-1].replace(",", ""))
    return result


def instructions_per_step(tree: Path, cache: Path | None, coupling: str, args, every: int) -> float:
    """Instructions executed per step (valgrind's count, the same on a busy or an idle machine):
    the difference of two runs of 100 and 100 + ``--instructions`` steps, start-up cancelled. Both
    runs stay below step 1000, where the track makes its periodic full step (fmu_track/model.py,
    commit), so that the difference holds ordinary steps only."""
    if args.warmup + 100 + args.instructions >= 1000:
        raise SystemExit(f"--instructions {args.instructions} with --warmup {args.warmup}: the runs must stay "
                         f"below step 1000 (at most {899 - args.warmup})")
    measure(tree, cache, coupling, args, every, steps=1)  # builds the tree's FMUs, if not cached: not counted
    short = measure(tree, cache, coupling, args, every, steps=100, valgrind=True)["instructions"]
    long = measure(tree, cache, coupling, args, every, steps=100 + args.instructions, valgrind=True)["instructions"]
    return (long - short) / args.instructions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--warmup", type=int, default=300)
    parser.add_argument("--every", type=int, nargs="+", default=[1, 10], help="record every n-th step")
    parser.add_argument("--baseline", default="30559ca", help="git commit to run beside this tree")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("--cars", type=int, default=0, help=argparse.SUPPRESS)  # (train_scaling.py's trains)
    parser.add_argument("--fmus", default="python", help=argparse.SUPPRESS)  # (train_scaling.py's native FMUs)
    parser.add_argument("--breakdown", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--profile", action="store_true",
                        help="with --child: print cProfile's top functions of the timed loop to stderr")
    parser.add_argument("--instructions", type=int, default=0, metavar="STEPS",
                        help="also count instructions per step under valgrind over this many steps (slow: "
                             "minutes per run; exact on a shared machine)")
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.steps, args.warmup, args.every[0], args.breakdown, args.profile,
                               args.cars, args.fmus)))
        sys.stdout.flush()
        os._exit(0)  # pythonfmu FMUs with numpy can abort at interpreter exit (tests/conftest.py)
    print(f"one coupled step, default scenario (car, Δt = 0.1 ms), {args.steps} steps after {args.warmup} of "
          f"warm-up; this tree beside {args.baseline} in the same run (compare only within it). Mean, fastest "
          f"chunk of {CHUNK} steps and CPU time per step; speed-up of the fastest chunk\n")
    print("| coupling | recorded | code | µs/step | fastest chunk | CPU µs/step | speed-up | forces ft == mono "
          "| forces == baseline's |")
    print("|---|---|---|---|---|---|---|---|---|", flush=True)
    with built_baseline(args.baseline) as (base, base_cache):
        trees = {"this": (ROOT, None), args.baseline: (base, base_cache)}
        for every in args.every:
            runs = {(label, coupling): measure(tree, cache, coupling, args, every)
                    for label, (tree, cache) in trees.items() for coupling in ("feedthrough", "monolithic")}
            for coupling in ("feedthrough", "monolithic"):
                for label in trees:
                    r, b = runs[label, coupling], runs[args.baseline, coupling]
                    same = runs[label, "feedthrough"]["forces"] == runs[label, "monolithic"]["forces"]
                    print(f"| {coupling} | every {every} | {label} | {r['us_per_step']:.1f} | {r['best_us_per_step']:.1f} | "
                          f"{r['cpu_us_per_step']:.1f} | {b['best_us_per_step'] / r['best_us_per_step']:.2f} | "
                          f"{'bit-identical' if same else 'DIFFER'} | "
                          f"{'bit-identical' if r['forces'] == b['forces'] else 'differ'} |", flush=True)
        print("\nwhere a step goes (µs/step, timers around each part, every step recorded)\n")
        print("| coupling | code | " + " | ".join(CATEGORIES) + " | the rest (master, FMI, adapters) | total |")
        print("|---|---|" + "---|" * (len(CATEGORIES) + 2), flush=True)
        for coupling in ("feedthrough", "monolithic"):
            for label, (tree, cache) in trees.items():
                r = measure(tree, cache, coupling, args, 1, True)
                parts = r["breakdown"]
                rest = r["us_per_step"] - sum(parts.values())
                print(f"| {coupling} | {label} | " + " | ".join(f"{parts[c]:.1f}" for c in CATEGORIES)
                      + f" | {rest:.1f} | {r['us_per_step']:.1f} |", flush=True)
        if args.instructions:
            print(f"\ninstructions per step (valgrind, {args.instructions} steps)\n")
            print("| coupling | recorded | this | " + args.baseline + " | ratio |")
            print("|---|---|---|---|---|", flush=True)
            for every in args.every:
                for coupling in ("feedthrough", "monolithic"):
                    counts = [instructions_per_step(tree, cache, coupling, args, every) for tree, cache in trees.values()]
                    print(f"| {coupling} | every {every} | {counts[0]:,.0f} | {counts[1]:,.0f} | "
                          f"{counts[1] / counts[0]:.2f} |", flush=True)


if __name__ == "__main__":
    main()
