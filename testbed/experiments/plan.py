"""What a sweep will do before it does it: the number of runs, the grid, and an estimate of
the CPU time from runs measured on a 2-core container (`testbed sweep SPEC --dry-run`)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from testbed import config
from testbed.experiments.results import run_status


@dataclass(frozen=True)
class Measured:
    cpu_s: float      # CPU seconds of one whole run (episode, logs, plots), one thread
    steps: int        # the steps that run took
    robots: int


# Semantic runs at the world's default team, default config, measured as the process's CPU time
# (resource.getrusage) around testbed.runner.run_to_dir with plots, imports already warm, one
# thread, on a 2-core x86-64 container: seed 0 for small and warehouse/realistic; warehouse/ideal
# the mean of seven seeds (45-52 s each). Keyed by (world, perception.mode); other team sizes
# and step limits are scaled by run_cpu_s.
MEASURED: dict[tuple[str, str], Measured] = {
    ("small", "ideal"): Measured(cpu_s=4.3, steps=33, robots=2),
    ("small", "realistic"): Measured(cpu_s=10.3, steps=37, robots=2),
    ("warehouse", "ideal"): Measured(cpu_s=48.0, steps=213, robots=4),
    ("warehouse", "realistic"): Measured(cpu_s=132.0, steps=268, robots=4),
}


def run_cpu_s(cfg: config.Config) -> float | None:
    """Estimated CPU seconds of one run: the measured run of its world and perception, scaled
    linearly by team size (each robot renders and perceives) and by the step limit where it
    cuts the mission short (or, with run.stop_when_done off, runs past it). None: no figure."""
    m = MEASURED.get((cfg.world.name, cfg.perception.mode))
    if m is None:
        return None
    steps = cfg.run.max_steps if not cfg.run.stop_when_done else min(cfg.run.max_steps, m.steps)
    return m.cpu_s * (cfg.run.robots / m.robots) * (steps / m.steps)


def _minutes(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def _values(values: list) -> str:
    return ", ".join(str(v) for v in values)


def describe(spec, out: Path, workers: int | None, executor: str) -> str:
    """The dry run's text. Loads every run's config (a bad key fails here, as in a real run)."""
    from testbed.experiments.sweep import check

    pts = check(spec)
    cfgs = [config.load(spec.world_path, overrides=p.params) for p in pts]
    grid_points = len(pts) // len(spec.seeds)
    lines = [f"sweep {spec.name}: {len(pts)} runs on {spec.world} "
             f"({grid_points} grid point{'s' * (grid_points != 1)} x {len(spec.seeds)} seeds), into {out}"]
    if spec.base:
        lines.append("  base   " + ", ".join(f"{k}={v}" for k, v in spec.base.items()))
    for i, (k, values) in enumerate(spec.grid.items()):
        lines.append(f"  {'grid' if i == 0 else '':<6} {k}: {_values(values)}")
    lines.append(f"  seeds  {_values(spec.seeds)}")
    done = sum(run_status(out / "runs" / p.id) == "ok" for p in pts) if (out / "runs").is_dir() else 0
    if done:
        lines.append(f"  {done} of {len(pts)} runs already finished in {out}: they are skipped")
    costs = [run_cpu_s(c) for c, p in zip(cfgs, pts) if run_status(out / "runs" / p.id) != "ok"]
    known = [c for c in costs if c is not None]
    if known:
        total = sum(known)
        unknown = len(costs) - len(known)
        lines.append(f"  CPU time, estimated: about {_minutes(total)} for {len(known)} runs"
                     + (f" (+ {unknown} runs of worlds without a measured figure)" if unknown else ""))
        lines.append("    scaled from runs measured on a 2-core x86-64 container by world, perception,")
        lines.append("    team size and step limit; a mission's length varies with seed and mode, so +-50 %")
        parallel = workers or (1 if executor == "local" else None)
        if parallel:
            wall = total / min(parallel, max(len(known), 1))
            lines.append(f"  wall time with {parallel} worker{'s' * (parallel != 1)}: about {_minutes(wall)}")
    elif costs:
        lines.append("  CPU time: no measured figure for this world and perception")
    lines.append("dry run: nothing was run or written")
    return "\n".join(lines)
