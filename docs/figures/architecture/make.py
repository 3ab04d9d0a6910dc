"""Draw docs/figures/architecture/layers.png, the picture of docs/architecture.md:
``python docs/figures/architecture/make.py``. The layers are those of the import contracts in
pyproject.toml ([tool.importlinter]); the column on the right is the path of one step."""
from pathlib import Path

from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

# (row from the top, x, width, title, folder) of each box; rows are the layers
BOXES = {
    "cli": (0, 0.0, 10.0, "entry points", "orchestrator/cli.py · run.py · export.py"),
    "verification": (1, 0.0, 4.9, "verification", "orchestrator/verification/"),
    "tipm": (1, 5.1, 2.3, "TIPM", "orchestrator/tipm/"),
    "study": (1, 7.6, 2.4, "studies", "orchestrator/study/"),
    "scenario": (2, 0.0, 10.0, "scenario: the input, checked", "orchestrator/scenario.py"),
    "coupling": (3, 0.0, 10.0, "coupling: driver, schemes, monolithic loop", "orchestrator/coupling/"),
    "excitation": (4, 0.0, 3.2, "excitation", "orchestrator/excitation/"),
    "fmus": (4, 3.4, 3.2, "FMUs: build, cache, load", "orchestrator/fmus/"),
    "results": (4, 6.8, 3.2, "results", "orchestrator/results/"),
    "basics": (5, 0.0, 10.0, "basics: errors, variable names, signals",
               "orchestrator/errors.py · interface.py · interrupts.py"),
    "track": (6.5, 0.0, 4.9, "track: FE model, CCM window, contact", "fmu_track/"),
    "vehicle": (6.5, 5.1, 4.9, "vehicle: car, train, moving loads", "fmu_vehicle/"),
}
STEP = [  # the path of one step, drawn as a column on the right: (what, its folder)
    ("scenario: checked, irregularity made", "orchestrator/scenario.py"),
    ("FMUs: built, instantiated, started static", "orchestrator/fmus/"),
    ("scheme: doStep of both FMUs", "orchestrator/coupling/schemes.py"),
    ("contact: Hertz forces by Newton", "fmu_track/contact.py"),
    ("writer: the step's record → results.h5", "orchestrator/results/writer.py"),
]
ROW_H, GAP = 0.8, 0.35



def draw(path: Path) -> Path:
    fig = Figure(figsize=(12, 8), dpi=110)
    ax = fig.add_axes([0.01, 0.01, 0.98, 0.94])
    for key, (row, x, w, title, folder) in BOXES.items():
        y = -(row * (ROW_H + GAP)) - ROW_H
        fmu = key in ("track", "vehicle")
        ax.add_patch(FancyBboxPatch((x, y), w, ROW_H, boxstyle="round,pad=0.02,rounding_size=0.08",
                                    fc="#dde8f3" if fmu else "#f1f1f1", ec="#335" if fmu else "#555", lw=1.2))
        ax.text(x + w / 2, y + ROW_H * 0.62, title, ha="center", va="center", fontsize=10.5, weight="bold")
        ax.text(x + w / 2, y + ROW_H * 0.27, folder, ha="center", va="center", fontsize=9, family="monospace")
    ax.text(13.6, 0.05, "one step", ha="center", va="bottom", fontsize=11, weight="bold", color="#b03020")
    for i, (what, folder) in enumerate(STEP):
        y = -0.1 - i * 1.45
        ax.add_patch(FancyBboxPatch((11.2, y - 0.9), 4.8, 0.9, boxstyle="round,pad=0.02,rounding_size=0.08",
                                    fc="#fbeeea", ec="#b03020", lw=1.2))
        ax.text(13.6, y - 0.33, f"{i + 1}  {what}", ha="center", va="center", fontsize=9.5)
        ax.text(13.6, y - 0.68, folder, ha="center", va="center", fontsize=8.5, family="monospace")
        if i:
            ax.add_patch(FancyArrowPatch((13.6, y + 0.55), (13.6, y + 0.02), arrowstyle="-|>", mutation_scale=14,
                                         color="#b03020", lw=1.5))
    ax.annotate("", xy=(-0.35, -5 * (ROW_H + GAP) - ROW_H), xytext=(-0.35, 0), arrowprops=dict(arrowstyle="-|>", color="#555"))
    ax.text(-0.5, -2.8, "imports point down only (lint-imports)", rotation=90, ha="right", va="center", fontsize=9.5, color="#555")
    ax.plot([-0.2, 10.2], [-6.2 * (ROW_H + GAP) + 0.2] * 2, ls="--", color="#999", lw=1)
    ax.text(5, -6.2 * (ROW_H + GAP) + 0.32, "orchestrator above · the FMU packages below, each alone (each FMU bundles its own)",
            ha="center", fontsize=9, color="#555")
    ax.set_xlim(-1.0, 16.2)
    ax.set_ylim(-6.5 * (ROW_H + GAP) - ROW_H - 0.1, 0.15)
    ax.axis("off")
    fig.suptitle("vtim: the layers, and the path of one step", fontsize=13, weight="bold")
    fig.savefig(path)
    return path


if __name__ == "__main__":
    print(draw(Path(__file__).with_name("layers.png")))
