"""Bad input through the command line, in-process: every case exits with code 2 and exactly one
line on stderr starting `testbed: error:`, no traceback, and leaves every file as it was (the
--out folder absent or unchanged). No case may start an episode: all are refused before."""
from __future__ import annotations

import os
import random
import shutil
import subprocess
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml

from testbed.cli.main import main

SHELF_STARTS = "world.starts=[{x: 5.75, y: 4.8}, {x: 1.5, y: 6.5}]"   # the first inside small's shelf row
SMALL_SPEC = {"world": "small", "base": {"perception.mode": "ideal", "run.max_steps": 5},
              "grid": {"mode": ["oracle"]}, "seeds": 1}


def _lock(folder: Path) -> bool:
    """Make folder unwritable: chmod for a user, the immutable flag for root (root ignores modes)."""
    if os.geteuid() != 0:
        folder.chmod(0o555)
        return True
    chattr = shutil.which("chattr")
    return bool(chattr) and subprocess.run([chattr, "+i", str(folder)], capture_output=True).returncode == 0


def _unlock(folder: Path) -> None:
    if os.geteuid() != 0:
        folder.chmod(0o755)
    elif shutil.which("chattr"):
        subprocess.run([shutil.which("chattr"), "-i", str(folder)], capture_output=True)


@pytest.fixture
def inputs(tmp_path, monkeypatch):
    """The files the cases refer to, in tmp_path, which is also the working directory (so the
    default runs/ and sweeps/ folders would land there)."""
    from PIL import Image

    monkeypatch.chdir(tmp_path)
    e = SimpleNamespace(tmp=tmp_path, out=str(tmp_path / "out"))
    e.file = tmp_path / "a_file.txt"
    e.file.write_text("not a folder\n")
    e.below_file = str(e.file / "out")
    (tmp_path / "empty.yaml").write_text("")
    (tmp_path / "comments.yaml").write_text("# only a comment\n")
    (tmp_path / "no_world.yaml").write_text("run: {robots: 2}\n")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    (tmp_path / "syntax.yaml").write_text("world: {name: x\n  size: [1, 2\n")
    (tmp_path / "not_urdf.urdf").write_text("<robot name='x'><link")
    (tmp_path / "model.txt").write_text("not a model\n")
    e.spec = tmp_path / "spec.yaml"
    e.spec.write_text(yaml.safe_dump(SMALL_SPEC))
    for name, base in {"spec_inf": {"rates.step_s": float("inf")},
                       "spec_urdf": {"robot.urdf": "/nonexistent/bot.urdf"},
                       "spec_model": {"world.models": [{"path": "no_such_model.urdf", "x": 5, "y": 2}]},
                       "spec_size": {"world.size": [1e6, 1e6]}}.items():
        (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump({**SMALL_SPEC, "base": {**SMALL_SPEC["base"], **base}}))
    (tmp_path / "spec_empty.yaml").write_text("")
    e.image = tmp_path / "img.png"
    Image.new("RGB", (32, 24), (120, 40, 200)).save(e.image)
    e.not_image = tmp_path / "notimage.png"
    e.not_image.write_text("this is text, not a PNG\n")
    e.random_ckpt = tmp_path / "random.pth"
    e.random_ckpt.write_bytes(random.Random(0).randbytes(4096))
    e.empty_ckpt = tmp_path / "empty.pth"
    e.empty_ckpt.write_bytes(b"")
    # a run folder whose metrics.json was cut off, a sweep folder whose table is not Parquet
    e.run_truncated = tmp_path / "run_truncated"
    e.run_truncated.mkdir()
    (e.run_truncated / "metrics.json").write_text('{"steps": 12, "completed": tr')
    e.run_garbage = tmp_path / "run_garbage"
    e.run_garbage.mkdir()
    (e.run_garbage / "metrics.json").write_bytes(random.Random(1).randbytes(300))
    e.sweep_corrupt = tmp_path / "sweep_corrupt"
    (e.sweep_corrupt / "runs").mkdir(parents=True)
    (e.sweep_corrupt / "results.parquet").write_bytes(b"PAR1" + random.Random(2).randbytes(500))
    e.sweep_truncated = tmp_path / "sweep_truncated"
    e.sweep_truncated.mkdir()
    (e.sweep_truncated / "results.parquet").write_bytes(b"PAR1\x15\x04")
    e.neither = tmp_path / "neither"
    e.neither.mkdir()
    e.locked = tmp_path / "locked"
    e.locked.mkdir()
    locked = _lock(e.locked)
    e.locked_out = str(e.locked / "out") if locked else None
    yield e
    if locked:
        _unlock(e.locked)


@pytest.fixture
def no_episode(monkeypatch):
    """Any episode, route or sweep run that starts fails the case."""
    import testbed.episode
    import testbed.benchmarks.localize
    import testbed.experiments.sweep

    def started(*a, **k):
        raise AssertionError("an episode started: the input was not refused before")

    monkeypatch.setattr(testbed.episode.Episode, "__init__", started)
    monkeypatch.setattr(testbed.benchmarks.localize, "run_seed", started)
    monkeypatch.setattr(testbed.experiments.sweep, "run_one", started)


def _run(*extra):
    return lambda e: ["run", "small", "--perception", "ideal", "--steps", "3", "--out", e.out, *extra]


def _set(item):
    return _run("--set", item)


def _sweep(spec="spec.yaml", out=None):
    return lambda e: ["sweep", str(e.tmp / spec), "--out", out(e) if out else e.out]


CASES = {
    # run: the world file
    "run empty world file": lambda e: ["run", "empty.yaml", "--out", e.out],
    "run world file of comments only": lambda e: ["run", "comments.yaml", "--out", e.out],
    "run world file without world:": lambda e: ["run", "no_world.yaml", "--out", e.out],
    "run world file holding a list": lambda e: ["run", "list.yaml", "--out", e.out],
    "run world file with a syntax error": lambda e: ["run", "syntax.yaml", "--out", e.out],
    "run missing world file": lambda e: ["run", "missing.yaml", "--out", e.out],
    "run unknown world": lambda e: ["run", "no-such-world", "--out", e.out],
    # run: the world it builds
    "run start pose inside a shelf": _set(SHELF_STARTS),
    "run start pose outside the boundary": _set("world.starts=[{x: 50, y: 1}, {x: 1.5, y: 6.5}]"),
    "run missing robot.urdf": _set("robot.urdf=/nonexistent/bot.urdf"),
    "run robot.urdf not XML": lambda e: _set(f"robot.urdf={e.tmp / 'not_urdf.urdf'}")(e),
    "run robot wheel joint missing": _set("robot.left_wheels=[no_such_joint]"),
    "run missing world.models path": _set("world.models=[{path: no_such_model.urdf, x: 5, y: 2}]"),
    "run world.models not URDF or SDF": lambda e: _set(f"world.models=[{{path: {e.tmp / 'model.txt'}, "
                                                       "x: 5, y: 2}]")(e),
    "run target inside an obstacle": _set("world.targets.fixed=[[5.75, 4.8]]"),
    # run: NaN and infinity
    "run step_s inf": _set("rates.step_s=.inf"),
    "run step_s nan": _set("rates.step_s=.nan"),
    "run physics_hz inf": _set("rates.physics_hz=.inf"),
    "run camera_x nan": _set("robot.camera_x=.nan"),
    "run camera_x -inf": _set("robot.camera_x=-.inf"),
    "run noise.scale nan text": _set("noise.scale=nan"),
    "run world.size inf": _set("world.size=[.inf, 8]"),
    "run start pose nan": _set("world.starts=[{x: .nan, y: 4}, {x: 1.5, y: 6.5}]"),
    "run channel.loss nan": _set("channel.loss=.nan"),
    # run: sizes and rates
    "run world.size 1e6": _set("world.size=[1e6, 1e6]"),
    "run world.size 300 m": _set("world.size=[300, 8]"),
    "run physics_hz 1e9": _set("rates.physics_hz=1e9"),
    "run step_s 1e6": _set("rates.step_s=1e6"),
    "run grid cells": _set("coordination.grid_cell_m=0.0001"),
    "run edge cells": _set("scene.edge_cell_m=0.00001"),
    "run edge_grid": _set("perception.edge_grid=1000000"),
    "run robots 0": lambda e: ["run", "small", "--robots", "0", "--out", e.out],
    "run unknown key": _set("coordination.alfa=1"),
    "run missing --config": lambda e: _run("--config", str(e.tmp / "none.yaml"))(e),
    # run: the output folder
    "run --out an existing file": lambda e: _run()(e)[:-1] + [str(e.file)],
    "run --out below a file": lambda e: _run()(e)[:-1] + [e.below_file],
    "run --out unwritable folder": lambda e: _run()(e)[:-1] + [e.locked_out],
    # sweep
    "sweep --out an existing file": _sweep(out=lambda e: str(e.file)),
    "sweep --out below a file": _sweep(out=lambda e: e.below_file),
    "sweep --out unwritable folder": _sweep(out=lambda e: e.locked_out),
    "sweep base step_s inf": _sweep("spec_inf.yaml"),
    "sweep missing robot.urdf": _sweep("spec_urdf.yaml"),
    "sweep missing world.models path": _sweep("spec_model.yaml"),
    "sweep world.size 1e6": _sweep("spec_size.yaml"),
    "sweep empty spec": _sweep("spec_empty.yaml"),
    "sweep unknown preset": lambda e: ["sweep", "--preset", "no-such-preset", "--out", e.out],
    "sweep neither spec nor preset": lambda e: ["sweep", "--out", e.out],
    # reproduce
    "reproduce --out an existing file": lambda e: ["reproduce", "--out", str(e.file)],
    "reproduce --out below a file": lambda e: ["reproduce", "--out", e.below_file],
    "reproduce --out unwritable folder": lambda e: ["reproduce", "--out", e.locked_out],
    "reproduce --seeds 0": lambda e: ["reproduce", "--seeds", "0", "--out", e.out],
    # report
    "report corrupt results.parquet": lambda e: ["report", str(e.sweep_corrupt)],
    "report truncated results.parquet": lambda e: ["report", str(e.sweep_truncated)],
    "report truncated metrics.json": lambda e: ["report", str(e.run_truncated)],
    "report metrics.json of random bytes": lambda e: ["report", str(e.run_garbage)],
    "report neither run nor sweep": lambda e: ["report", str(e.neither)],
    "report missing folder": lambda e: ["report", str(e.tmp / "missing")],
    "report --out an existing file": lambda e: ["report", str(e.run_truncated), "--out", str(e.file)],
    # localize
    "localize --route nan": lambda e: ["localize", "small", "--seeds", "1", "--route", "nan"],
    "localize --route inf": lambda e: ["localize", "small", "--seeds", "1", "--route", "inf"],
    "localize --route below 1": lambda e: ["localize", "small", "--seeds", "1", "--route", "0.5"],
    "localize --set nan": lambda e: ["localize", "small", "--seeds", "1", "--set", "noise.scale=.nan"],
    "localize world.size 1e6": lambda e: ["localize", "small", "--seeds", "1", "--set", "world.size=[1e6, 1e6]"],
    "localize --out an existing file": lambda e: ["localize", "small", "--seeds", "1", "--out", str(e.file)],
    "localize --out below a file": lambda e: ["localize", "small", "--seeds", "1", "--out", e.below_file],
    # edges
    "edges predict not an image": lambda e: ["edges", "predict", str(e.not_image), "--out", e.out],
    "edges predict random-bytes checkpoint": lambda e: ["edges", "predict", str(e.image), "--checkpoint",
                                                        str(e.random_ckpt), "--out", e.out],
    "edges predict empty checkpoint": lambda e: ["edges", "predict", str(e.image), "--checkpoint",
                                                 str(e.empty_ckpt), "--out", e.out],
    "edges predict --out below a file": lambda e: ["edges", "predict", str(e.image), "--out", e.below_file],
    "edges predict --out unwritable": lambda e: ["edges", "predict", str(e.image), "--out", e.locked_out],
    "edges train --minutes nan": lambda e: ["edges", "train", "--minutes", "nan", "--out", str(e.tmp / "w.pt")],
    "edges train --minutes inf": lambda e: ["edges", "train", "--minutes", "inf", "--out", str(e.tmp / "w.pt")],
}


def _tree(root: Path) -> dict[str, bytes | None]:
    """Every path below root with its bytes (None for a folder)."""
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None) for p in sorted(root.rglob("*"))}


def test_the_battery_is_large_enough():
    assert len(CASES) >= 40
    assert {c.split()[0] for c in CASES} >= {"run", "sweep", "report", "reproduce", "localize", "edges"}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_is_refused_in_one_line(case, inputs, no_episode, capsys):
    argv = CASES[case](inputs)
    if None in argv:
        pytest.skip("this machine cannot make a folder unwritable")
    before = _tree(inputs.tmp)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    out, err = capsys.readouterr()
    assert exit_.value.code == 2, (argv, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("testbed: error:"), (argv, err)
    assert "Traceback" not in out + err
    assert _tree(inputs.tmp) == before, f"{case} wrote or changed files"


def test_messages_give_the_reason(inputs, no_episode, capsys):
    """Bounds say why they exist; a refused file is named."""
    expected = {"run world.size 1e6": "200 m a side", "run physics_hz 1e9": "physics steps",
                "run grid cells": "in memory", "run camera_x nan": "robot.camera_x",
                "run empty world file": "empty.yaml", "run start pose inside a shelf": "inside an obstacle",
                "report truncated metrics.json": "metrics.json",
                "report corrupt results.parquet": "results.parquet",
                "edges predict random-bytes checkpoint": "random.pth",
                "run --out below a file": "a_file.txt", "localize --route nan": "finite"}
    for case, words in expected.items():
        with pytest.raises(SystemExit):
            main(CASES[case](inputs))
        err = capsys.readouterr().err
        assert words in err, (case, err)


def test_a_sweep_run_with_unreadable_metrics_is_unfinished(tmp_path):
    from testbed.experiments.results import run_status

    (tmp_path / "metrics.json").write_text('{"steps": 4')
    assert run_status(tmp_path) == "pending"
    (tmp_path / "metrics.json").write_text('{"steps": 4}')
    assert run_status(tmp_path) == "ok"


def test_report_counts_a_run_with_truncated_metrics_as_unfinished(tmp_path):
    from testbed.report.html import load_rows

    for name, text in (("done", '{"steps": 4, "completed": true}'), ("cut", '{"steps": 4, "comp')):
        (tmp_path / "runs" / name).mkdir(parents=True)
        (tmp_path / "runs" / name / "metrics.json").write_text(text)
    rows, _ = load_rows([tmp_path])
    assert {Path(r["run_dir"]).name: r["status"] for r in rows} == {"done": "ok", "cut": "pending"}


def test_preflight_draws_the_episodes_world():
    """The layout the preflight checks is the one the episode builds from the same seed."""
    from testbed.sim.seeds import Seeds
    from testbed.preflight import world_rng

    assert world_rng(7).random() == Seeds.split(7, 3).world.random()


def test_a_short_team_key_in_the_environment_is_refused_before_writing(inputs, no_episode, capsys, monkeypatch):
    monkeypatch.setenv("TESTBED_TEAM_KEY", "short")
    before = _tree(inputs.tmp)
    with pytest.raises(SystemExit) as exit_:
        main(["run", "small", "--mode", "semantic", "--out", inputs.out])
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_.value.code == 2 and len(err) == 1 and "TESTBED_TEAM_KEY" in err[0]
    assert _tree(inputs.tmp) == before


def test_edges_on_a_missing_gpu_are_refused_before_writing(inputs, no_episode, capsys, monkeypatch):
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    before = _tree(inputs.tmp)
    with pytest.raises(SystemExit) as exit_:
        main(["run", "small", "--set", "perception.edge_backend=cuda", "--out", inputs.out])
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_.value.code == 2 and len(err) == 1 and "no CUDA device" in err[0]
    assert _tree(inputs.tmp) == before
