"""Reproduce the paper's headline comparison: run the `paper` preset (warehouse, 4 and 6
robots, semantic vs raw, the same seeds for both modes), write its report and return the table
of our medians beside the paper's numbers.

By default the robots perceive as the paper's do (`perception: ideal`: true pose, targets
from the segmentation); `perception="realistic"` runs the same comparison on estimated pose
and noisy sensing, which is this testbed's addition (and about ten times slower).

bounds=True also runs the `oracle` (unlimited, lossless, instant channel) and `none` (no radio)
modes on the same seeds: what any communication scheme can give at best and at worst. The
table then shows their medians beside raw and semantic."""
from __future__ import annotations

import dataclasses
from pathlib import Path

from testbed.experiments import sweep


def reproduce(out: str | Path, workers: int | None = None, seeds: int | None = None,
              progress: bool = True, perception: str = "ideal",
              allow_other_code: bool = False, bounds: bool = False) -> tuple[dict, Path, str]:
    """Returns the sweep summary, the report page and the side-by-side table as text."""
    from testbed.report import figures, html

    spec = sweep.with_seeds(sweep.preset("paper"), seeds)
    grid = dict(spec.grid)
    if bounds:
        grid["run.mode"] = list(grid["run.mode"]) + [m for m in figures.BOUND_MODES if m not in grid["run.mode"]]
    spec = dataclasses.replace(spec, base={**spec.base, "perception.mode": perception}, grid=grid)
    out = Path(out)
    summary = sweep.run_sweep(spec, out, workers=workers, progress=progress, allow_other_code=allow_other_code)
    page = html.build([out], out / "report")
    rows, _ = html.load_rows([out])
    return summary, page, figures.paper_table_text(rows)
