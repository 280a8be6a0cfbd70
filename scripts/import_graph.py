"""The package's internal import graph: its circles and the imports that point up the layering.

Reads every module under testbed/ and cli/ (installed as testbed.cli) with `ast`, lists each
import of another testbed module as module-level or inside a function, and checks the graph
against LAYERS below, bottom first: a module may import modules on its own layer or lower ones.

    python scripts/import_graph.py            # circles and upward imports, exit 1 if any circle
    python scripts/import_graph.py --edges    # every internal import, with its kind
    python scripts/import_graph.py --json     # the same figures for a test or a script
"""
from __future__ import annotations

import argparse
import ast
import fnmatch
import json
import sys
from pathlib import Path
from typing import NamedTuple

import networkx as nx

ROOT = Path(__file__).resolve().parents[1]
# folder -> the package name it is installed as (setup.py maps cli/ into testbed.cli)
SOURCES = {"testbed": "testbed", "cli": "testbed.cli"}

# Bottom first. A module takes the layer that names it exactly, else the first layer with a
# pattern that matches its name; a package's __init__ sits on the layer of its modules.
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("core", ("testbed", "testbed.types", "testbed.errors", "testbed.geometry", "testbed.settings_base",
              "testbed.*.settings", "testbed.config", "testbed.worlds_index", "testbed.assets",
              "testbed.history", "testbed.trace", "testbed.profiling", "testbed.plugins", "testbed.provenance",
              "testbed.tables", "testbed.comms.keys", "testbed.sim.quiet", "testbed.config_index",
              "testbed.progress")),
    ("sensors", ("testbed.sensors", "testbed.sensors.*")),
    ("sim", ("testbed.sim", "testbed.sim.*")),
    ("robot", ("testbed.robot", "testbed.robot.*", "testbed.sim.carry")),
    ("estimation", ("testbed.estimation", "testbed.estimation.*")),
    ("perception", ("testbed.perception", "testbed.perception.*")),
    ("comms", ("testbed.comms", "testbed.comms.*")),
    ("scene", ("testbed.scene", "testbed.scene.*")),
    ("coordination", ("testbed.coordination", "testbed.coordination.*")),
    ("scoring", ("testbed.scoring", "testbed.scoring.*")),
    ("runtime", ("testbed.sensing", "testbed.agent", "testbed.episode", "testbed.faults", "testbed.pipeline",
                 "testbed.modes", "testbed.modes.*")),
    ("report", ("testbed.report", "testbed.report.*")),
    ("viz", ("testbed.viz", "testbed.viz.*")),
    ("experiments", ("testbed.preflight", "testbed.runner", "testbed.experiments", "testbed.experiments.*")),
    ("tools", ("testbed.benchmarks", "testbed.benchmarks.*", "testbed.edge_training", "testbed.edge_training.*")),
    ("cli", ("testbed.cli", "testbed.cli.*", "testbed.__main__")),
]


class Import(NamedTuple):
    source: str
    target: str
    line: int
    kind: str          # "module" (runs on import) or "function" (runs when the function is called)


def module_files() -> dict[str, Path]:
    """Every module's dotted name -> its file."""
    found = {}
    for folder, package in SOURCES.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            parts = list(path.relative_to(ROOT / folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join([package, *parts])] = path
    return found


def layer_of(module: str) -> int | None:
    """The layer that names the module exactly, else the lowest one with a matching pattern."""
    for rank, (_, patterns) in enumerate(LAYERS):
        if module in patterns:
            return rank
    for rank, (_, patterns) in enumerate(LAYERS):
        if any(fnmatch.fnmatchcase(module, p) for p in patterns):
            return rank
    return None


def _resolve(name: str, modules: dict[str, Path]) -> str | None:
    """The longest known module that `name` is or lies in (an imported class or function -> its module)."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def _imports_of(module: str, path: Path, modules: dict[str, Path]) -> list[Import]:
    tree = ast.parse(path.read_text(), filename=str(path))
    is_package = path.name == "__init__.py"
    found: list[Import] = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            inner = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            kind = "function" if in_function else "module"
            names: list[str] = []
            if isinstance(child, ast.Import):
                names = [a.name for a in child.names]
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:          # relative: count up from this module's package
                    anchor = module.split(".")[: len(module.split(".")) - child.level + (1 if is_package else 0)]
                    base = ".".join(anchor + ([base] if base else []))
                names = [f"{base}.{a.name}" for a in child.names]
            for name in names:
                target = _resolve(name, modules)
                if target and target != module:
                    found.append(Import(module, target, child.lineno, kind))
            visit(child, inner)

    visit(tree, False)
    return found


def collect() -> tuple[dict[str, Path], list[Import]]:
    modules = module_files()
    imports = [imp for name, path in modules.items() for imp in _imports_of(name, path, modules)]
    return modules, imports


def analyse() -> dict:
    modules, imports = collect()
    graph = nx.DiGraph()
    graph.add_nodes_from(modules)
    graph.add_edges_from((i.source, i.target) for i in imports)
    circles = [sorted(c) for c in nx.strongly_connected_components(graph) if len(c) > 1]
    kinds: dict[tuple[str, str], set[str]] = {}
    for i in imports:
        kinds.setdefault((i.source, i.target), set()).add(i.kind)
    upward = sorted((s, t, "module" if "module" in k else "function") for (s, t), k in kinds.items()
                    if None not in (layer_of(s), layer_of(t)) and layer_of(t) > layer_of(s))
    return {
        "modules": len(modules),
        "imports": graph.number_of_edges(),
        "imports_by_kind": {k: sum(1 for ks in kinds.values() if k in ks) for k in ("module", "function")},
        "circles": sorted(circles),
        "upward": [{"source": s, "target": t, "kind": k,
                    "from_layer": LAYERS[layer_of(s)][0], "to_layer": LAYERS[layer_of(t)][0]}
                   for s, t, k in upward],
        "unlayered": sorted(m for m in modules if layer_of(m) is None),
        "edges": [{"source": i.source, "target": i.target, "line": i.line, "kind": i.kind} for i in imports],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--edges", action="store_true", help="list every internal import")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args(argv)
    result = analyse()
    if args.json:
        print(json.dumps(result if args.edges else {k: v for k, v in result.items() if k != "edges"}, indent=1))
        return 1 if result["circles"] else 0
    if args.edges:
        for e in result["edges"]:
            print(f"{e['source']}:{e['line']} -> {e['target']}  ({e['kind']})")
    print(f"{result['modules']} modules, {result['imports']} internal imports "
          f"({result['imports_by_kind']['module']} module-level, "
          f"{result['imports_by_kind']['function']} inside functions; a pair may be both)")
    print(f"layers, bottom first: {', '.join(name for name, _ in LAYERS)}")
    print(f"circles: {len(result['circles'])}")
    for c in result["circles"]:
        print("  " + " <-> ".join(c))
    print(f"upward imports: {len(result['upward'])}")
    for u in result["upward"]:
        print(f"  {u['source']} ({u['from_layer']}) -> {u['target']} ({u['to_layer']}), {u['kind']}-level")
    if result["unlayered"]:
        print(f"modules on no layer: {', '.join(result['unlayered'])}")
    return 1 if result["circles"] else 0


if __name__ == "__main__":
    sys.exit(main())
