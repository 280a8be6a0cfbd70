"""Agreement of two folders of 8-bit edge maps, matched by file stem: ours (from `testbed edges
predict`) against reference outputs of the official PiDiNet implementation on the same images.
Reports grey-level differences per image; a map agrees when no pixel differs by more than the
tolerance."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

EDGE_MAP_SUFFIXES = (".png", ".bmp", ".tif", ".tiff", ".pgm")   # lossless formats only


class EdgeCompareError(ValueError):
    """The folders cannot be compared (missing, empty, unreadable or mismatched maps)."""


@dataclass(frozen=True)
class MapAgreement:
    name: str
    max_diff: int            # grey levels
    mean_diff: float
    differing: float         # fraction of pixels that differ at all

    def agrees(self, tolerance: int) -> bool:
        return self.max_diff <= tolerance


def edge_maps(folder: str | Path) -> dict[str, Path]:
    """Stem -> path of the lossless image files directly in `folder`."""
    folder = Path(folder)
    if not folder.is_dir():
        raise EdgeCompareError(f"{folder} is not a folder")
    maps = {p.stem: p for p in sorted(folder.iterdir()) if p.suffix.lower() in EDGE_MAP_SUFFIXES}
    if not maps:
        raise EdgeCompareError(f"{folder} holds no edge maps ({', '.join(EDGE_MAP_SUFFIXES)})")
    return maps


def _grey(path: Path) -> np.ndarray:
    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("L"), dtype=np.int16)
    except OSError as e:
        raise EdgeCompareError(f"cannot read {path}: {e}") from None


def compare_edge_maps(ours: str | Path, reference: str | Path) -> list[MapAgreement]:
    """One MapAgreement per reference map, in name order. Every reference map needs a map of
    ours with the same stem and size; extra maps of ours are ignored."""
    mine, theirs = edge_maps(ours), edge_maps(reference)
    missing = sorted(set(theirs) - set(mine))
    if missing:
        raise EdgeCompareError(f"{len(missing)} reference map(s) have no counterpart in {ours}: "
                               f"{', '.join(missing[:5])}")
    rows = []
    for name, ref_path in theirs.items():
        a, b = _grey(mine[name]), _grey(ref_path)
        if a.shape != b.shape:
            raise EdgeCompareError(f"{name}: ours is {a.shape[1]}x{a.shape[0]}, "
                                   f"the reference {b.shape[1]}x{b.shape[0]}")
        d = np.abs(a - b)
        rows.append(MapAgreement(name, int(d.max()), float(d.mean()), float(np.mean(d > 0))))
    return rows
