"""scene_<step>.png: one robot's shared scene (fused edge cells, anchors, objects coloured by
status, in its estimated frame) over the true layout's outline, with its estimated and true pose.

Cheap on purpose: edges and anchors are one raster image at the edge cell, not scatter plots,
and the figures are small (SNAPSHOT_WIDTH_IN at SNAPSHOT_DPI)."""
from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from testbed.scene.snapshots import Snapshot  # noqa: E402
from testbed.sim.world import label_colour  # noqa: E402
from testbed.types import Status  # noqa: E402

SNAPSHOT_WIDTH_IN = 5.0
SNAPSHOT_DPI = 90
EDGE_RGB = (0.35, 0.45, 0.8)
ANCHOR_RGB = (1.0, 0.6, 0.2)
STATUS_COLOURS = {Status.UNASSIGNED: "white", Status.CLAIMED: "gold", Status.CARRIED: "darkorange",
                  Status.DELIVERED: "limegreen"}


def _raster(s: Snapshot) -> np.ndarray:
    """RGBA image [row along y, column along x]: anchors, with edges drawn over them."""
    edges = s.edge_grid()
    img = np.zeros(edges.shape + (4,), np.float32)
    if len(s.anchors_xy):
        ij = np.floor((s.anchors_xy - s.edge_origin) / s.edge_cell).astype(np.int64)
        ok = (ij >= 0).all(axis=1) & (ij[:, 0] < edges.shape[0]) & (ij[:, 1] < edges.shape[1])
        img[ij[ok, 0], ij[ok, 1]] = (*ANCHOR_RGB, 0.8)
    img[edges] = (*EDGE_RGB, 1.0)
    return img.transpose(1, 0, 2)


def _outline(ax, layout) -> None:
    w, h = layout.size
    ax.add_patch(Rectangle((0, 0), w, h, fill=False, lw=0.8, ec="k", zorder=3))
    for x0, y0, x1, y1 in layout.footprints:
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, lw=0.6, ec="k", zorder=3))
    x0, y0, x1, y1 = layout.depot
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color=(0.2, 0.8, 0.3), alpha=0.2, lw=0))
    for x, y, label in layout.targets:
        ax.plot(x, y, "s", ms=7, mfc="none", mec=label_colour(label)[:3], mew=0.8)


def _pose(ax, pose, colour: str) -> None:
    x, y, th = pose
    ax.plot(x, y, "o", ms=4, color=colour)
    ax.arrow(x, y, 0.8 * np.cos(th), 0.8 * np.sin(th), width=0.05, color=colour, length_includes_head=True)


def draw_snapshot(s: Snapshot, layout, path: Path) -> None:
    w, h = layout.size
    fig, ax = plt.subplots(figsize=(SNAPSHOT_WIDTH_IN, SNAPSHOT_WIDTH_IN * h / w + 0.6))
    img = _raster(s)
    x0, y0 = s.edge_origin
    ax.imshow(img, origin="lower", interpolation="nearest",
              extent=(x0, x0 + img.shape[1] * s.edge_cell, y0, y0 + img.shape[0] * s.edge_cell))
    _outline(ax, layout)
    for x, y, label, status in s.objects:
        ax.plot(x, y, "o", ms=6, mfc=STATUS_COLOURS[Status(status)], mec=label_colour(label)[:3], mew=1.5)
    _pose(ax, s.pose_true, "black")
    _pose(ax, s.pose_est, "red")
    ax.set_xlim(-1, w + 1)
    ax.set_ylim(-1, h + 1)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=6)
    handles = [Line2D([], [], ls="none", marker="o", mfc=c, mec="k", label=st.name.lower())
               for st, c in STATUS_COLOURS.items()]
    handles += [Line2D([], [], color="black", label="true pose"), Line2D([], [], color="red", label="estimate"),
                Line2D([], [], color="k", lw=0.6, label="true outline"),
                Line2D([], [], ls="none", marker="s", color=EDGE_RGB, label="edges"),
                Line2D([], [], ls="none", marker="s", color=ANCHOR_RGB, label="anchors")]
    ax.legend(handles=handles, fontsize=5, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.06), frameon=False)
    ax.set_title(f"robot {s.robot} scene · step {s.step} · {len(s.objects)} objects · "
                 f"{len(s.anchors_xy)} anchors", fontsize=7)
    tmp = Path(str(path) + ".part.png")
    fig.savefig(tmp, dpi=SNAPSHOT_DPI, bbox_inches="tight")
    plt.close(fig)
    os.replace(tmp, path)


def draw_snapshots(snapshots: list[Snapshot], layout, out: Path) -> list[Path]:
    paths = []
    for s in snapshots:
        path = Path(out) / f"scene_{s.step:04d}.png"
        draw_snapshot(s, layout, path)
        paths.append(path)
    return paths
