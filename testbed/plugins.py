"""Registries of the components a researcher swaps: run modes, channel models, edge front ends
and detectors. A component is named three ways: a built-in name ("semantic"), an import path
"package.module:ClassName" (the current directory is searched too, so a file beside the user
resolves), or the name of an installed plugin's entry point in the registry's group
(e.g. [options.entry_points] testbed.modes = mine = mypkg.policy:Mine)."""
from __future__ import annotations

import importlib
import os
import sys
from importlib.metadata import entry_points


class Registry:
    def __init__(self, kind: str, group: str, builtins: dict[str, str]):
        """kind: what it holds, for messages; group: the entry-point group; builtins: name ->
        "module:Class", imported only when chosen (torch, Open3D and pybullet load slowly)."""
        self.kind, self.group, self.builtins = kind, group, dict(builtins)

    def plugins(self) -> dict:
        return {ep.name: ep for ep in entry_points(group=self.group)}

    def names(self) -> list[str]:
        return list(self.builtins) + sorted(set(self.plugins()) - set(self.builtins))

    def problem(self, name: str) -> str | None:
        """Why name selects nothing (one line), or None when it does."""
        if name in self.builtins or name in self.plugins():
            return None
        if ":" not in name:
            return f"unknown {self.kind} {name!r}: one of {', '.join(self.names())} or package.module:ClassName"
        try:
            self.get(name)
        except (ImportError, AttributeError, ValueError) as e:
            return f"cannot load {self.kind} {name!r}: {e}"
        return None

    def validate(self, name: str) -> str:
        """name, or ValueError with the one-line problem (for config validators)."""
        why = self.problem(name)
        if why:
            raise ValueError(why)
        return name

    def get(self, name: str) -> type:
        """The class a name selects."""
        if name in self.builtins:
            return _load(self.builtins[name])
        plugins = self.plugins()
        if name in plugins:
            return plugins[name].load()
        if ":" in name:
            return _load(name)
        raise ValueError(f"unknown {self.kind} {name!r}")


def _load(path: str) -> type:
    module, _, attr = path.partition(":")
    if not module or not attr:
        raise ValueError("expected package.module:ClassName")
    if os.getcwd() not in sys.path and "" not in sys.path:
        sys.path.append(os.getcwd())   # `testbed run` from a folder holding the user's module
    obj = importlib.import_module(module)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


MODES = Registry("mode", "testbed.modes", {
    "semantic": "testbed.modes.semantic:Semantic",
    "raw": "testbed.modes.raw:Raw",
    "oracle": "testbed.modes.oracle:Oracle",
    "none": "testbed.modes.none:NoRadio",
})
CHANNELS = Registry("channel model", "testbed.channels", {
    "lossy": "testbed.comms.channel:Channel",
})
EDGES = Registry("edge front end", "testbed.edges", {
    "pidinet": "testbed.perception.edge_frontends:PidinetEdges",
    "canny": "testbed.perception.edge_frontends:CannyEdges",
    "ideal": "testbed.perception.edge_frontends:IdealEdges",
})
DETECTORS = Registry("detector", "testbed.detectors", {
    "colour": "testbed.perception.detectors:ColourTargets",
    "ideal": "testbed.perception.detectors:IdealTargets",
})
