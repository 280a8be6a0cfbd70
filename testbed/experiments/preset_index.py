"""The shipped sweep presets (testbed/experiments/presets/*.yaml), read with yaml alone so the
command line can list them and offer them as choices without importing the simulator."""
from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from importlib.abc import Traversable

import yaml


@dataclass(frozen=True)
class PresetInfo:
    name: str
    world: str
    runs: int            # grid points x seeds
    description: str     # the preset's one-line `description:`


def preset_dir() -> Traversable:
    return resources.files("testbed.experiments") / "presets"


def preset_names() -> list[str]:
    return sorted(p.name[:-5] for p in preset_dir().iterdir() if p.name.endswith(".yaml"))


def preset_path(name: str) -> Traversable:
    return preset_dir() / f"{name}.yaml"


def _runs(data: dict) -> int:
    grid = data.get("grid") or {}
    seeds = data.get("seeds", 1)
    n_seeds = len(seeds) if isinstance(seeds, list) else int(seeds)
    return math.prod(len(v) for v in grid.values()) * n_seeds


def preset_info(name: str) -> PresetInfo:
    data = yaml.safe_load(preset_path(name).read_text()) or {}
    return PresetInfo(name, str(data.get("world", "?")), _runs(data), str(data.get("description", "")))
