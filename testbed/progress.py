"""Progress bars on a terminal (tqdm): an episode's bar counts targets delivered and shows the
step, a sweep's bar counts runs and names those in progress with their step."""
from __future__ import annotations

import shutil
import sys

FALLBACK_COLUMNS = 100   # a terminal that reports 0 columns (some CI consoles, serial lines)


def bar_width() -> tuple[int | None, bool]:
    """(ncols, dynamic) for tqdm: follow the terminal, or a fixed width where it reports none."""
    cols = shutil.get_terminal_size((0, 0)).columns
    return (None, True) if cols > 0 else (FALLBACK_COLUMNS, False)


def on_terminal() -> bool:
    return sys.stderr.isatty()


def new_bar(**kw):
    from tqdm import tqdm

    ncols, dynamic = bar_width()
    return tqdm(ncols=ncols, dynamic_ncols=dynamic, leave=True, file=sys.stderr, **kw)


def run_postfix(step: int, max_steps: int) -> str:
    return f"step {step}/{max_steps}"


def episode_bar(max_steps: int, label: str):
    """On a terminal, a bar of targets delivered with the step beside it, left on screen at the
    end; nothing otherwise. Returns (callback, close)."""
    if not on_terminal():
        return None, lambda: None
    bars = []

    def update(step, delivered, targets):
        if not bars:   # the number of targets is known once the world is built
            bars.append(new_bar(total=targets, desc=label, unit="target"))
        bars[0].n = delivered
        bars[0].set_postfix_str(run_postfix(step, max_steps), refresh=False)
        bars[0].refresh()

    return update, lambda: bars and bars[0].close()


def short_name(run_id: str) -> str:
    """A sweep run's readable part: grid values and seed, without the hash."""
    return run_id.rsplit("_", 1)[0]


def sweep_postfix(failed: int, running: dict[str, int | None], room: int = 60) -> str:
    """'failed 1 | scale-2_mode-raw_seed-0 @120, ...': the runs in progress and their step (None:
    step not known, e.g. on a Ray cluster); as many as fit in `room` characters."""
    parts = [f"{short_name(i)}" + (f" @{s}" if s is not None else "") for i, s in running.items()]
    shown, used = [], 0
    for p in parts:
        if shown and used + len(p) > room:
            shown.append(f"+{len(parts) - len(shown)} more")
            break
        shown.append(p)
        used += len(p) + 2
    text = f"failed {failed}"
    return f"{text} | running {', '.join(shown)}" if shown else text
