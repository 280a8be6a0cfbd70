"""Where a result came from: the testbed version, the git commit and whether the checkout had
uncommitted changes, the UTC date, Python and the versions of the packages that shape results,
and the host's CPU. Recorded in every metrics.json (under "provenance") and in the schema
metadata of every Parquet table, so a figure can be traced back to the code that made it."""
from __future__ import annotations

import datetime as _dt
import platform
import subprocess
from functools import lru_cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

# distributions whose versions change numbers: physics, numerics, the edge net, ICP, the filter
KEY_PACKAGES = ("pybullet", "numpy", "scipy", "torch", "open3d", "kiss-icp", "filterpy", "pyarrow")
GIT_TIMEOUT_S = 10


def dist_version(dist: str) -> str | None:
    try:
        return version(dist)
    except PackageNotFoundError:
        return None


def git_output(*args: str) -> str | None:
    """git's output in the package's folder; None without git or outside a checkout."""
    try:
        r = subprocess.run(["git", *args], cwd=Path(__file__).resolve().parent, capture_output=True,
                           text=True, timeout=GIT_TIMEOUT_S)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() if r.returncode == 0 else None


def cpu_model() -> str | None:
    """The CPU's model name (Linux /proc/cpuinfo; elsewhere what platform reports)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


@lru_cache(maxsize=1)
def _static() -> dict:
    """What does not change while a process lives (the dirty flag is read once too: a run
    started from a tree is described by the tree as it was then)."""
    commit = git_output("rev-parse", "HEAD")
    # tracked files only: run folders and caches inside a checkout do not make it dirty
    status = git_output("status", "--porcelain", "--untracked-files=no") if commit else None
    return {
        "testbed_version": dist_version("testbed"),
        "git_commit": commit,
        "git_dirty": None if status is None else bool(status),
        "python": platform.python_version(),
        "packages": {p: dist_version(p) for p in KEY_PACKAGES},
        "cpu": cpu_model(),
        "platform": platform.platform(),
    }


def provenance() -> dict:
    """A fresh record: the static part and the current UTC date (ISO 8601, seconds)."""
    date = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    static = _static()
    return {**static, "packages": dict(static["packages"]), "date_utc": date}
