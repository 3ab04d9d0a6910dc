"""Wall time of a run's plots: this tree's plots (six figures, three panels each) against a
baseline commit's plots module (default main: three figures, two panels), drawn from the same
result folder in the same process, alternating, so that a loaded machine slows both alike.

    python benchmarks/plots.py RESULT_FOLDER [--baseline main] [--repeat 3]
"""
from __future__ import annotations

import argparse
import importlib.util
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def baseline_module(commit: str):
    """The baseline's orchestrator/results/plots.py, loaded as a module of this tree's package
    (its relative imports, ``.writer`` and ``.statistics``, resolve to this tree's)."""
    source = subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:orchestrator/results/plots.py"],
                            capture_output=True, text=True, check=True).stdout
    path = Path(tempfile.mkdtemp(prefix="vtim-plots-")) / "plots_baseline.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("orchestrator.results.plots_baseline", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def draw(module, folder: Path, out: Path) -> tuple[float, int]:
    started = time.perf_counter()
    figures = module.figures(folder)
    for name, fig in figures.items():
        fig.savefig(out / f"{name}.png", dpi=110, pil_kwargs={"compress_level": 1})
    return time.perf_counter() - started, len(figures)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="a result folder of vtim run (results.h5)")
    parser.add_argument("--baseline", default="main")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    from orchestrator.results import plots

    base = baseline_module(args.baseline)
    times = {"this": [], args.baseline: []}
    counts = {}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            for label, module in (("this", plots), (args.baseline, base)):
                seconds, counts[label] = draw(module, args.folder, Path(tmp))
                times[label].append(seconds)
    this, old = statistics.median(times["this"]), statistics.median(times[args.baseline])
    print(f"plots of {args.folder} (median of {args.repeat}, alternating):")
    print("| tree | figures | wall time [s] | per figure [s] |")
    print("|---|---|---|---|")
    for label, seconds in (("this", this), (args.baseline, old)):
        print(f"| {label} | {counts[label]} | {seconds:.2f} | {seconds / counts[label]:.2f} |")
    print(f"ratio this / {args.baseline}: {this / old:.2f} in all, "
          f"{(this / counts['this']) / (old / counts[args.baseline]):.2f} per figure")


if __name__ == "__main__":
    main()
