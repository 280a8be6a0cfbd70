"""`testbed report`: a self-contained page from sweep and run folders, rendered by a real
browser when one is installed; the paper table and the sensitivity figures from plain rows."""
import json
import re
import shutil
import subprocess
import sys

import pytest

from test_sweep import SPEC, shared_sweep
from testbed.config import ConfigError
from testbed.report import figures as F
from testbed.report import html

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out, _ = shared_sweep(tmp_path_factory)
    page = html.build([out], tmp_path_factory.mktemp("report"))
    return out, page


def test_page_is_self_contained(report):
    _, page = report
    text = page.read_text()
    imgs = re.findall(r"<img [^>]*>", text)
    assert len(imgs) >= 4  # bars, trajectories, progress, sensitivity to team size
    assert all('src="data:image/png;base64,' in i for i in imgs)
    assert "<script" not in text and "http://" not in text and "https://" not in text
    for name in ("bars", "trajectories", "progress", "sensitivity_robots"):
        assert (page.parent / f"{name}.png").stat().st_size > 1000, name
        assert (page.parent / f"{name}.pdf").stat().st_size > 1000, name
        assert (page.parent / f"{name}.csv").read_text().count("\n") >= 2, name   # a header and numbers
    assert "Beside the paper" not in text   # no warehouse runs of the paper's modes: nothing to compare
    out, _ = report
    prov = json.loads(next((out / "runs").glob("*/metrics.json")).read_text())["provenance"]
    inputs = text[text.index("<h2>Inputs</h2>"):]                    # the provenance of the runs
    assert prov["date_utc"][:10] in inputs and f"numpy {prov['packages']['numpy']}" in inputs
    assert (prov["git_commit"] or "—") in inputs
    assert not list(page.parent.glob("*.part*"))  # written atomically


def test_run_folders_several_inputs_and_snapshots(report, tmp_path):
    out, _ = report
    run = next((out / "runs").iterdir())
    copy = tmp_path / "one-run"
    shutil.copytree(run, copy)
    shutil.copy(out / "runs" / run.name / "trajectories.png", copy / "scene_0001.png")
    page = html.build([copy], tmp_path / "single")
    assert "Scene snapshots" in page.read_text() and "scene_0001.png" in page.read_text()
    both = html.build([out, copy], tmp_path / "both")
    # the copy is the same configuration and seed as a run of the sweep: counted once, with a warning
    assert "8 runs" in both.read_text() and "Warning: 1 run given more than once" in both.read_text()


def test_report_cli(report, tmp_path):
    out, _ = report
    r = subprocess.run([sys.executable, "-m", "testbed", "report", str(out), "--out", str(tmp_path / "r")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "r" / "index.html").is_file() and "index.html" in r.stdout
    r = subprocess.run([sys.executable, "-m", "testbed", "report", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "neither a run folder" in r.stderr


def test_reproduce_runs_preset_and_prints_table(report, monkeypatch):
    from testbed.experiments import reproduce
    from testbed.experiments import sweep as sw

    out, _ = report
    monkeypatch.setattr(sw, "preset", lambda name: sw.parse_spec(SPEC))  # the tiny sweep, already run
    summary, page, table = reproduce.reproduce(out, progress=False)
    assert summary["skipped"] == 8 and page == out / "report" / "index.html" and page.is_file()
    assert table.splitlines()[0].startswith("channel: built-in, B_max")      # which channel the runs used
    assert table.splitlines()[1].split()[:3] == ["robots", "metric", "paper"] and "205.2" in table


def test_reproduce_with_bounds_adds_oracle_and_none(report, monkeypatch):
    from testbed.experiments import reproduce
    from testbed.experiments import sweep as sw

    out, _ = report
    seen = []
    real = sw.run_sweep
    monkeypatch.setattr(sw, "run_sweep", lambda spec, *a, **k: seen.append(spec) or real(sw.parse_spec(SPEC), *a, **k))
    reproduce.reproduce(out, progress=False, bounds=True, seeds=2)
    spec = seen[0]
    assert spec.grid["run.mode"] == ["semantic", "raw", "oracle", "none"] and spec.seeds == [0, 1]
    assert spec.grid["run.robots"] == [4, 6] and spec.base["perception.mode"] == "ideal"


def test_channel_table_counts_a_logged_run_without_drops_as_zero():
    base = {"status": "ok", "world": "warehouse", "robots": 6, "seed": 0}
    rows = [{**base, "mode": "raw", "comm_latency_steps.raw": 7.0, "comm_dropped.tail-drop": 140},
            {**base, "mode": "raw", "seed": 1, "comm_latency_steps.raw": 9.0, "comm_dropped.tail-drop": None},
            {**base, "mode": "semantic", "comm_latency_steps.semantic": 0.0},
            {**base, "mode": "raw", "seed": 2, "comm_dropped.tail-drop": 500},   # older code: no packet log
            {**base, "mode": "oracle"}]
    text = html.channel_table(rows)
    assert "latency, raw [steps]" in text and "dropped at queue: tail-drop" in text
    assert "<td>8 [7–9]</td><td>—</td><td>70 [0–140]</td>" in text        # raw: two logged runs
    assert "<td>—</td><td>0 [0–0]</td><td>0 [0–0]</td>" in text           # semantic: no drops
    assert "500" not in text and "oracle" not in text
    assert html.channel_table([{**base, "mode": "oracle"}]) is None


def test_not_a_result_folder(tmp_path):
    with pytest.raises(ConfigError, match="neither a run folder"):
        html.load_rows([tmp_path])


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (apt-get install chromium)")
def test_chromium_renders_every_image(report, tmp_path):
    _, page = report
    # a copy with a probe that marks each image once the page has loaded (the page has no script)
    probe = ("<script>addEventListener('load',()=>{for(const i of document.images)"
             "i.dataset.ok=String(i.complete&&i.naturalWidth>0)})</script></body>")
    check = tmp_path / "check.html"
    check.write_text(page.read_text().replace("</body>", probe))
    r = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                        "--disable-background-networking", "--disable-component-update", "--disable-sync",
                        f"--user-data-dir={tmp_path / 'profile'}", "--enable-logging=stderr", "--v=0",
                        "--dump-dom", check.as_uri()], capture_output=True, text=True, timeout=120)
    imgs = re.findall(r"<img [^>]*>", r.stdout)
    assert len(imgs) >= 4, r.stderr[-2000:]
    assert all('data-ok="true"' in i for i in imgs)
    console = [line for line in r.stderr.splitlines() if ":CONSOLE" in line or "Uncaught" in line]
    assert not console, console


def _rows():
    """Synthetic finished runs: semantic/raw x 4/6 robots x noise 0.5/1/2 x 3 seeds."""
    rows = []
    for mode, bits, steps in (("semantic", 5e6, 300), ("raw", 4e8, 700)):
        for n in (4, 6):
            for scale in (0.5, 1.0, 2.0):
                for seed in range(3):
                    rows.append({"status": "ok", "mode": mode, "robots": n, "seed": seed, "world": "warehouse",
                                 "noise.scale": scale, "comm_bits": bits * n * scale + seed,
                                 "steps": steps + 10 * seed, "distance_m": 2000.0 + n + seed,
                                 "targets_delivered": 12, "targets_total": 12})
    return rows


def test_paper_table_medians_and_ratios():
    table = F.paper_table(_rows())
    comm4 = next(r for r in table if r["robots"] == 4 and r["metric"].startswith("communication"))
    # held at noise.scale=1 (the default), median over the three seeds
    assert comm4["ours_semantic"] == pytest.approx(20.000001) and comm4["ours_raw"] == pytest.approx(1600.000001)
    assert comm4["ours_ratio"] == pytest.approx(80, rel=1e-6) and comm4["paper_ratio"] == pytest.approx(205.2 / 5.4)
    assert comm4["seeds"] == 3
    text = F.paper_table_text(_rows())
    assert "858.6" in text and "80.00x" in text and "oracle" not in text  # bounds not run: no columns


def test_paper_table_shows_the_bounds_where_they_were_run():
    rows = _rows() + [{"status": "ok", "mode": "none", "robots": n, "seed": s, "world": "warehouse",
                       "noise.scale": 1.0, "comm_bits": 0, "steps": 900 + s, "distance_m": 5000.0,
                       "targets_delivered": 12, "targets_total": 12} for n in (4, 6) for s in range(3)]
    table = F.paper_table(rows)
    steps6 = next(r for r in table if r["robots"] == 6 and r["metric"].startswith("completion"))
    assert steps6["ours_none"] == 901 and steps6["ours_oracle"] is None and steps6["seeds"] == 3
    header = F.paper_table_text(rows).splitlines()[0]
    assert "ours none" in header and "ours oracle" not in header
    assert "ours none" in html.paper_section(rows)


def test_sensitivity_and_bars_from_rows():
    rows = _rows()
    assert F.sensitivity_keys(rows) == ["noise.scale", "robots"]
    for key in ("noise.scale", "robots"):
        made = F.sensitivity(rows, key)
        assert made is not None and len(made.fig.axes) == 4  # comm, steps, distance, delivered: what the rows have
        assert made.fig.get_size_inches()[0] * F.DPI <= html.COLUMN_PX
        points = [p for p in made.numbers if p["metric"] == "steps" and p["mode"] == "raw"]
        assert {p["n"] for p in points} == {3}   # three seeds, held at one value of the other parameters
        assert {p["interval"] for p in points} == {"min-max"}
    assert F.bars(rows) is not None
    kept, notes = F.baseline(rows, {"robots"})
    assert notes == ["noise.scale=1.0"] and len(kept) == len(rows) // 3


def test_the_paper_table_only_beside_warehouse_runs_of_its_modes():
    assert html.has_paper_runs(_rows())
    assert not html.has_paper_runs([{**r, "world": "small"} for r in _rows()])
    assert not html.has_paper_runs([{**r, "mode": "oracle"} for r in _rows()])


def test_quality_table_per_configuration_from_rows():
    base = {"world": "w", "mode": "semantic", "robots": 4}
    rows = [{**base, "scene.align": True, "anchor_error_m": 0.3, "max_duplicate_lifetime_steps": 3},
            {**base, "scene.align": False, "anchor_error_m": 0.4, "max_duplicate_lifetime_steps": 0},
            {**base, "scene.align": False, "anchor_error_m": 0.5, "max_duplicate_lifetime_steps": 1},
            {**base, "scene.align": False, "anchor_error_m": 9.0, "status": "failed"}]
    table = html.quality_table(rows)
    assert "scene.align" in table and "anchor error [m]" in table and "longest duplicate" in table
    assert "0.45 [0.4–0.5]" in table and "9" not in table   # failed runs are not scored
    assert "ATE EKF" not in table                             # no run has it: no column
    assert html.quality_table([{**base, "steps": 10}]) is None


# ---------------------------------------------------------------- a pose-noise study

# 3 noise scales x 2 seeds on the small world, short episodes: the shape of a sensitivity study
NOISE_SPEC = {"name": "noise", "world": "small", "base": {"perception.mode": "ideal", "run.max_steps": 8},
              "grid": {"noise.scale": [0.5, 1.0, 2.0], "mode": ["semantic"]}, "seeds": 2}
QUALITY = {"anchor_error_m", "object_error_mission_m", "detection_median_error_m", "duplicate_entities",
           "max_duplicate_lifetime_steps"}


@pytest.fixture(scope="module")
def noise_study(tmp_path_factory):
    from testbed.experiments import sweep as sw

    out = tmp_path_factory.mktemp("noise-sweep")
    sw.run_sweep(sw.parse_spec(NOISE_SPEC), out, workers=2, progress=False, plot=False)
    return out, html.build([out], tmp_path_factory.mktemp("noise-report"))


def _csv(path):
    import csv

    with open(path) as f:
        return list(csv.DictReader(f))


def test_noise_study_report_plots_quality_with_n_and_bands_never_below_zero(noise_study):
    _, page = noise_study
    points = _csv(page.parent / "sensitivity_noise.scale.csv")
    assert QUALITY <= {p["metric"] for p in points}                   # what noise changes is plotted
    assert {p["noise.scale"] for p in points} == {"0.5", "1.0", "2.0"}
    assert {p["n"] for p in points} == {"2"} and {p["interval"] for p in points} == {"min-max"}
    for p in points:
        assert 0.0 <= float(p["lo"]) <= float(p["median"]) <= float(p["hi"]), p
    assert all(float(p["hi"]) <= 1.0 for p in points if p["metric"] == "detection_recall_3m")
    for name in ("sensitivity_noise.scale", "bars", "trajectories", "progress"):   # the numbers beside each PNG
        assert (page.parent / f"{name}.png").is_file() and (page.parent / f"{name}.csv").is_file(), name
    text = page.read_text()
    assert "percentile bootstrap" in text and "min-max below" in text   # the statistic, stated
    assert "Beside the paper" not in text and "Warning" not in text
    traj = _csv(page.parent / "trajectories.csv")
    assert traj and traj[0]["noise.scale"] == "1.0"   # the noise level the trajectories show


def test_a_run_given_with_its_sweep_is_counted_once_with_a_warning(noise_study, tmp_path, capsys):
    out, _ = noise_study
    run = sorted((out / "runs").iterdir())[0]
    page = html.build([out, run], tmp_path / "r").read_text()
    assert "6 runs" in page and "Warning: 1 run given more than once" in page
    assert "given more than once" in capsys.readouterr().err
    points = _csv(tmp_path / "r" / "sensitivity_noise.scale.csv")
    assert {p["n"] for p in points} == {"2"}


def test_results_table_is_described_and_loads_into_pandas(noise_study):
    import pyarrow.parquet as pq

    from testbed import tables

    out, _ = noise_study
    described = {d["name"]: d for d in tables.describe(out / "results.parquet")}
    assert not [n for n, d in described.items() if d["description"] == tables.UNDOCUMENTED]
    assert described["distance_m"]["unit"] == "m" and "config noise.scale" in described["noise.scale"]["description"]
    assert "run.mode" not in described and "perception" not in described   # no column repeats another
    meta = pq.read_schema(out / "results.parquet").metadata
    assert meta[b"testbed.table"] == b"results" and b"git_commit" in meta[b"testbed.provenance"]
    pd = pytest.importorskip("pandas")
    df = pd.read_parquet(out / "results.parquet")
    assert len(df) == 6 and set(df["mode"]) == {"semantic"} and df["provenance.testbed_version"].notna().all()


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (apt-get install chromium)")
def test_chromium_figures_fit_the_page_column_unscaled(noise_study, tmp_path):
    import html as htmlmod

    _, page = noise_study
    # a copy with a probe: each figure's natural and rendered width, and the column's width
    probe = ("<script>addEventListener('load',()=>{const col=parseFloat(getComputedStyle(document.body).width);"
             "document.body.dataset.probe=JSON.stringify({col,figs:[...document.querySelectorAll('img.fig')]"
             ".map(i=>[i.naturalWidth,i.getBoundingClientRect().width])})})</script></body>")
    check = tmp_path / "check.html"
    check.write_text(page.read_text().replace("</body>", probe))
    flags = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--hide-scrollbars",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1280,2400"]
    r = subprocess.run(flags + ["--dump-dom", check.as_uri()], capture_output=True, text=True, timeout=120)
    found = re.search(r'data-probe="([^"]*)"', r.stdout)
    assert found, r.stderr[-2000:]
    probe = json.loads(htmlmod.unescape(found.group(1)))
    assert probe["col"] == html.COLUMN_PX and len(probe["figs"]) >= 4
    for natural, shown in probe["figs"]:
        assert 0 < natural <= probe["col"] and shown == natural   # shown 1:1: its 10 pt text stays 10 pt
    shot = tmp_path / "page.png"
    subprocess.run(flags + [f"--screenshot={shot}", page.as_uri()], capture_output=True, timeout=120)
    import numpy as np
    from PIL import Image

    with Image.open(shot) as img:
        grey = np.asarray(img.convert("L"))
    assert grey.shape == (2400, 1280) and len(np.unique(grey)) > 10   # drawn, not blank
