"""Progress bars, drawn in a pseudo-terminal: the run bar counts targets and shows the step and
stays on screen; a terminal reporting 0 columns gets a fixed width; the sweep bar names the
run in progress and its step."""
import fcntl
import os
import pty
import re
import struct
import subprocess
import sys
import termios

import yaml

from testbed import progress


def in_pty(args, cols: int, cwd=None) -> tuple[int, str]:
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, cols, 0, 0))
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES")}
    p = subprocess.Popen([sys.executable, "-m", "testbed", *args], stdin=slave, stdout=slave, stderr=slave,
                         env=env, cwd=cwd, close_fds=True)
    os.close(slave)
    out = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:   # the child closed its end
            break
        if not chunk:
            break
        out += chunk
    p.wait()
    os.close(master)
    return p.returncode, out.decode(errors="replace")


def test_run_bar_counts_targets_shows_steps_and_stays(tmp_path):
    rc, out = in_pty(["run", "small", "--mode", "oracle", "--perception", "ideal", "--no-plot",
                      "--out", str(tmp_path / "r")], cols=0)
    assert rc == 0, out
    frames = out.split("\r")
    last_bar = [f for f in frames if "small/oracle" in f][-1]
    assert re.search(r"3/3 .*step \d+/400", last_bar), last_bar
    assert len(last_bar.split("\n")[0]) == progress.FALLBACK_COLUMNS   # 0 columns: the fixed width
    assert out.index(last_bar) < out.index("targets_delivered")       # left on screen above the summary


def test_sweep_bar_names_the_run_in_progress_and_its_step(tmp_path):
    spec = tmp_path / "s.yaml"
    spec.write_text(yaml.safe_dump({"world": "small", "base": {"perception.mode": "ideal", "run.max_steps": 12},
                                    "grid": {"mode": ["oracle", "none"]}, "seeds": 1}))
    rc, out = in_pty(["sweep", str(spec), "--out", str(tmp_path / "o")], cols=160)
    assert rc == 0, out
    assert re.search(r"running mode-oracle_seed-0 @\d+", out), out[-2000:]
    assert re.search(r"running mode-none_seed-0 @\d+", out)
    assert "2/2" in out


def test_sweep_postfix_fits_its_room():
    running = {f"scale-{i}_mode-raw_seed-0_0123456789": 10 * i for i in range(6)}
    text = progress.sweep_postfix(1, running, room=60)
    assert text.startswith("failed 1 | running scale-0_mode-raw_seed-0 @0, scale-1_mode-raw_seed-0 @10")
    assert text.endswith("more") and "0123456789" not in text
    assert progress.sweep_postfix(0, {"a_h": None}) == "failed 0 | running a"
    assert progress.sweep_postfix(2, {}) == "failed 2"
