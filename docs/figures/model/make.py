"""Draw docs/figures/model/model.png: the vehicle, the Hertz contact, the slab track's layers
and the moving window of the cyclic calculation method. ``python docs/figures/model/make.py``."""
from pathlib import Path

from matplotlib.figure import Figure
from matplotlib.patches import FancyBboxPatch, Rectangle


def spring(ax, x, y0, y1, width=0.12, turns=4, **kw):
    """A zig-zag spring from (x, y0) down to (x, y1)."""
    import numpy as np

    ys = np.linspace(y0, y1, 2 * turns + 3)
    xs = [x] + [x + (width if i % 2 else -width) for i in range(2 * turns + 1)] + [x]
    ax.plot(xs, ys, color=kw.get("color", "k"), lw=0.9)


def damper(ax, x, y0, y1, color="k"):
    mid = (y0 + y1) / 2
    ax.plot([x, x], [y0, mid + 0.06], color=color, lw=0.9)
    ax.plot([x - 0.08, x - 0.08, x + 0.08, x + 0.08], [mid + 0.1, mid - 0.06, mid - 0.06, mid + 0.1], color=color, lw=0.9)
    ax.plot([x, x], [mid - 0.02, y1], color=color, lw=0.9)


def main() -> Path:
    fig = Figure(figsize=(11, 6.2))
    ax = fig.add_axes([0, 0, 1, 1])
    ax.set_xlim(-1.5, 21.5)
    ax.set_ylim(-4.75, 4.3)
    ax.axis("off")
    # vehicle: car body, two bogies, four wheelsets
    ax.add_patch(FancyBboxPatch((3.2, 3.0), 12.6, 0.8, boxstyle="round,pad=0.05", fc="#cfe0f3", ec="k"))
    ax.text(9.5, 3.4, "car body  M_c, J_c  (bounce z, pitch)", ha="center", va="center", fontsize=10)
    for bx in (5.0, 14.0):
        for sx in (bx - 0.5, bx + 0.5):
            spring(ax, sx - 0.12, 3.0, 2.25)
            damper(ax, sx + 0.18, 3.0, 2.25)
        ax.add_patch(FancyBboxPatch((bx - 1.6, 1.85), 3.2, 0.4, boxstyle="round,pad=0.03", fc="#e3ecd9", ec="k"))
        ax.text(bx, 2.05, "bogie M_t, J_t", ha="center", va="center", fontsize=8.5)
        for wx in (bx - 1.25, bx + 1.25):
            spring(ax, wx - 0.12, 1.85, 1.2)
            damper(ax, wx + 0.18, 1.85, 1.2)
            ax.add_patch(plt_circle(wx, 0.85, 0.35))
    ax.text(16.2, 2.6, "secondary\nk_s, c_s", fontsize=8, va="center")
    ax.text(16.2, 1.5, "primary\nk_p, c_p", fontsize=8, va="center")
    ax.text(3.75, 0.3, "wheelset M_w", fontsize=8, ha="center")
    # Hertz contact
    ax.annotate("Hertz contact per wheelset\nF = (δ/G)^1.5, δ = z_w − z_r − r(x)", xy=(3.75, 0.5), xytext=(-1.3, 1.3),
                fontsize=8.5, arrowprops={"arrowstyle": "->", "lw": 0.8})
    # irregular rail
    import numpy as np

    x = np.linspace(-1.0, 21.0, 400)
    ax.plot(x, 0.5 + 0.05 * np.sin(2 * np.pi * x / 3.1) + 0.03 * np.sin(2 * np.pi * x / 0.9), color="k", lw=2.2)
    ax.text(21.2, 0.5, "rail (Euler–Bernoulli beam, two rails as one)", fontsize=8.5, va="center", ha="right",
            bbox={"fc": "white", "ec": "none", "alpha": 0.8})
    layers = [(-0.1, "rail pads and fasteners every 0.65 m  k, c per rail per fastener", None),
              (-0.9, "slabs 6.5 m with joints (shear spring k_ss, c_ss): beams", "#d9d9d9"),
              (-1.7, "CA mortar  k, c per metre", None),
              (-2.5, "concrete support layer (CSL): beam", "#bfbfbf"),
              (-3.3, "subgrade  k, c per metre", None)]
    for y, label, colour in layers:
        if colour:
            for s0 in np.arange(-1.0, 21.0, 6.5):
                ax.add_patch(Rectangle((s0, y - 0.2), 6.43 if "slab" in label else 6.5, 0.4, fc=colour, ec="k", lw=0.6))
        else:
            for sx in np.arange(-0.7, 21.0, 0.65 if "pads" in label else 1.3):
                spring(ax, sx, y + 0.3, y - 0.3, width=0.06, turns=3)
        ax.text(21.2, y, label, fontsize=8.5, va="center", ha="right", bbox={"fc": "white", "ec": "none", "alpha": 0.85})
    ax.plot([-1.0, 21.0], [-3.65, -3.65], color="k", lw=1.2)
    ax.fill_between([-1.0, 21.0], -3.85, -3.65, color="#a0a0a0", hatch="////", lw=0)
    # moving window
    ax.add_patch(Rectangle((0.2, -4.0), 19.2, 5.0, fill=False, ec="C3", lw=1.6, ls="--"))
    ax.annotate("", xy=(20.6, -4.3), xytext=(17.5, -4.3), arrowprops={"arrowstyle": "->", "color": "C3", "lw": 1.5})
    ax.text(0.3, -4.35, "moving window (cyclic calculation method): a buffer L behind and ahead of the wheels;\n"
            "it shifts by N (whole slab pitches) as the vehicle advances: any distance in constant memory",
            color="C3", fontsize=8.5, va="center")
    ax.annotate("", xy=(19.0, 3.9), xytext=(15.5, 3.9), arrowprops={"arrowstyle": "->", "lw": 1.5})
    ax.text(17.2, 4.1, "v", fontsize=11, ha="center")
    ax.text(-1.3, 4.0, "vehicle FMU", fontsize=10, weight="bold")
    ax.text(-1.3, -0.55, "track FMU", fontsize=10, weight="bold")
    ax.text(-1.3, 2.0, "master", fontsize=10, weight="bold")
    out = Path(__file__).with_name("model.png")
    fig.savefig(out, dpi=110)
    return out


def plt_circle(x, y, r):
    from matplotlib.patches import Ellipse

    return Ellipse((x, y), 2 * r, 2 * r * 0.686, fc="white", ec="k", lw=1.2)  # round on the page (axes 23 × 8.9 units on 11 × 6.2 in)


if __name__ == "__main__":
    print(main())
