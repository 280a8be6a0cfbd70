"""The package's layering, read by scripts/import_graph.py: no import circles, every module on a
layer, and at most MAX_UPWARD imports that point up the layer order."""
import importlib.util
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "import_graph.py"
MAX_UPWARD = 5


def load():
    spec = importlib.util.spec_from_file_location("import_graph", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_no_circles_every_module_layered_few_upward_imports():
    result = load().analyse()
    assert result["modules"] > 50 and result["imports"] > 100      # it did read the package
    assert result["circles"] == []
    assert result["unlayered"] == [], "give these modules a layer in scripts/import_graph.py"
    assert len(result["upward"]) <= MAX_UPWARD, result["upward"]


def test_both_kinds_of_import_are_read():
    graph = load()
    edges = {(e["source"], e["target"], e["kind"]) for e in graph.analyse()["edges"]}
    assert ("testbed.config", "testbed.settings_base", "module") in edges
    # cli/ is read as testbed.cli, and its commands import what they run inside the command
    assert ("testbed.cli.main", "testbed.runner", "function") in edges


def test_a_circle_and_an_upward_import_are_found(tmp_path, monkeypatch):
    graph = load()
    pkg = tmp_path / "testbed"
    (pkg / "sensors").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sensors" / "__init__.py").write_text("")
    (pkg / "types.py").write_text("from testbed.sensors.gyro import Gyro\n")                   # core -> sensors: up
    (pkg / "sensors" / "gyro.py").write_text("def f():\n    from testbed.types import Status\n")
    monkeypatch.setattr(graph, "ROOT", tmp_path)
    monkeypatch.setattr(graph, "SOURCES", {"testbed": "testbed"})
    result = graph.analyse()
    assert result["circles"] == [["testbed.sensors.gyro", "testbed.types"]]
    assert [(u["source"], u["target"], u["kind"]) for u in result["upward"]] == [
        ("testbed.types", "testbed.sensors.gyro", "module")]


def test_a_module_named_exactly_takes_that_layer_over_a_pattern():
    graph = load()
    sim, robot = (next(i for i, (name, _) in enumerate(graph.LAYERS) if name == n) for n in ("sim", "robot"))
    assert graph.layer_of("testbed.sim.world") == sim
    assert graph.layer_of("testbed.sim.carry") == robot   # named exactly on the robot layer
    assert graph.layer_of("elsewhere.module") is None


def test_script_runs_and_exits_zero_without_circles():
    run = subprocess.run([sys.executable, str(SCRIPT)], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "circles: 0" in run.stdout
