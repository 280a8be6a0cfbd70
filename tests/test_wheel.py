"""The wheel works installed outside the checkout: URDFs and worlds travel as package data."""
import os
import site
import subprocess
import sys
import venv
from pathlib import Path

from conftest import REPO


def test_wheel_installs_and_runs_outside_checkout(tmp_path):
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                    "-w", str(dist), str(REPO)], check=True)
    wheel = next(dist.glob("testbed-*.whl"))
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    # the new environment sees this interpreter's packages (pybullet, torch, ...) whether this is a
    # system Python or a virtual environment: a system-site venv would see the base interpreter's
    # packages only. Plain path lines: the editable install's own .pth hooks there stay inactive.
    own_site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                              capture_output=True, text=True, check=True).stdout.strip()
    Path(own_site, "_outer_site.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
                   check=True)
    env = dict(os.environ, PYTHONPATH=str(target))
    work = tmp_path / "elsewhere"
    work.mkdir()
    code = ("import testbed, testbed.assets as a, testbed.worlds_index as w; "
            "print(testbed.__file__); print(a.urdf_path('diffbot.urdf')); print(sorted(w.shipped()))")
    r = subprocess.run([str(py), "-c", code], cwd=work, env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert all(str(REPO) not in line for line in lines[:2]), lines
    assert "warehouse" in lines[2] and "small" in lines[2]
    r = subprocess.run([str(py), "-m", "testbed", "run", "small", "--perception", "ideal", "--mode", "none",
                        "--steps", "5", "--no-plot", "--out", str(work / "r")], cwd=work, env=env,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert Path(work / "r" / "metrics.json").is_file()
