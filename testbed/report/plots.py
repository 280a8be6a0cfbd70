"""Figures of one run: true (solid) and estimated (dashed) trajectories over the layout."""
from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

MODEL_COLOUR = (0.35, 0.35, 0.6)   # the user's world.models: their planning footprints

from testbed.sim.world import KIND_COLOURS, label_colour  # noqa: E402


def draw_layout(ax, layout) -> None:
    w, h = layout.size
    ax.add_patch(Rectangle((0, 0), w, h, fill=False, lw=2, color="k"))
    x0, y0, x1, y1 = layout.depot
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color=(0.2, 0.8, 0.3), alpha=0.3, label="depot"))
    for b in layout.boxes:
        ax.add_patch(Rectangle((b.x - b.sx / 2, b.y - b.sy / 2), b.sx, b.sy, color=KIND_COLOURS[b.kind][:3]))
    # the footprints after the boxes' are those of world.models (testbed/sim/layout.py)
    for k, (x0, y0, x1, y1) in enumerate(layout.footprints[len(layout.boxes):]):
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color=MODEL_COLOUR, hatch="//", alpha=0.8,
                               label="model" if k == 0 else None))
    for x, y, label in layout.targets:
        ax.plot(x, y, "s", ms=6, color=label_colour(label)[:3], mec="k")
    ax.set_xlim(-0.5, w + 0.5)
    ax.set_ylim(-0.5, h + 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def trajectory_plot(result, path: Path, held: str = "") -> None:
    """held: the parameters the run was made at that studies vary (noise, loss), for the title."""
    m = result.metrics
    fig, ax = plt.subplots(figsize=(10, 10 * result.layout.size[1] / result.layout.size[0] + 1))
    draw_layout(ax, result.layout)
    for i, (tp, ep) in enumerate(zip(result.true_paths, result.est_paths)):
        line, = ax.plot(tp[:, 0], tp[:, 1], lw=1.2, label=f"robot {i}")
        if m.get("perception") != "ideal":
            ax.plot(ep[:, 0], ep[:, 1], "--", lw=0.8, color=line.get_color())
    ax.set_title(f"{m['world']} · {m['mode']} · {m['robots']} robots · seed {m['seed']} · "
                 f"{m['targets_delivered']}/{m['targets_total']} delivered in {m['steps']} steps"
                 + (f"\n{held}" if held else ""))
    ax.legend(loc="upper right", fontsize=7, ncol=2)
    tmp = Path(str(path) + ".part.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    os.replace(tmp, path)
