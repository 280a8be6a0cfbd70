"""Parameter sweeps: a YAML spec expands into runs (grid point x seed), each run goes into its
own folder DIR/runs/<id>, and the tidy table DIR/results.parquet is rebuilt from the folders.

Spec:
    name: pose-noise                  # optional; default: the file's stem
    description: one line for --list-presets   # optional
    world: warehouse                  # shipped name or a world YAML (relative to the spec)
    base: {run.robots: 4}             # dotted config keys applied to every run
    grid: {noise.scale: [0, 1, 2], mode: [semantic, raw]}   # every combination is run
    seeds: 5                          # or a list [0, 3, 7]

`mode` and `robots` (any run.* field) are shorthands for run.mode / run.robots. Each run's
run.seed is its listed seed, and the seed alone fixes the world layout, the sensor noise and
the channel draws: the same seed across modes gives the same world, so modes can be compared
pairwise seed by seed.

Resumable: a run whose folder has metrics.json (written last by the runner) is skipped, so an
interrupted sweep loses no finished run. A run that raises leaves failed.json with its error and
the sweep goes on; a rerun retries it.
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import itertools
import json
import logging
import os
import re
import socket
import threading
import traceback
import contextlib
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import yaml

from testbed import config, progress
from testbed.config import ConfigError
from testbed.experiments.preset_index import preset_names, preset_path  # noqa: F401 - preset_names is API
from testbed.experiments.results import (FAILED, PARAMS, read_run, run_status, write_atomic,
                                         write_json, write_table)

SPEC_KEYS = ("name", "description", "world", "base", "grid", "seeds")
EXECUTORS = ("local", "ray")
# one thread per run: parallelism comes from running several runs, not from BLAS/torch threads
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
# an unreachable --address fails within this many seconds (TCP probe, then ray.init)
RAY_PROBE_S = 5.0
RAY_CONNECT_S = 15.0


@dataclass(frozen=True)
class Spec:
    name: str
    world: str                    # as written in the spec (part of every run id)
    base: dict[str, Any]          # full dotted key -> value
    grid: dict[str, list]         # full dotted key -> values
    seeds: list[int]
    world_path: str               # where to load the world from (absolute for a file)
    description: str = ""

    def resolved(self) -> dict:
        return {"name": self.name, "world": self.world, "base": self.base, "grid": self.grid,
                "seeds": self.seeds}


@dataclass(frozen=True)
class Point:
    id: str
    params: dict[str, Any]        # base + grid values + run.seed: everything the run sets
    label: str                    # the grid values and seed, for messages


# ---------------------------------------------------------------- the spec

def _full_key(key: str, where: str) -> str:
    try:
        keys, _ = config.parse_override(f"{key}=0")
    except ConfigError as e:
        raise ConfigError(f"sweep {where}: {e}") from None
    full = ".".join(keys)
    if full == "run.seed":
        raise ConfigError(f"sweep {where}: set the seeds with 'seeds:', not {key}")
    return full


def _flat(d: dict, prefix: str = "") -> dict:
    """base may be nested ({noise: {scale: 2}}) or dotted ({noise.scale: 2}): both mean one key."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _seeds(value) -> list[int]:
    if isinstance(value, bool) or value is None:
        raise ConfigError("sweep seeds: expected a count or a list of seeds")
    if isinstance(value, int):
        if value < 1:
            raise ConfigError("sweep seeds: the count must be at least 1")
        return list(range(value))
    if isinstance(value, list) and value and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0
                                                 for s in value):
        if len(set(value)) != len(value):
            raise ConfigError("sweep seeds: listed twice")
        return list(value)
    raise ConfigError("sweep seeds: expected a count or a non-empty list of non-negative integers")


def parse_spec(data: dict, name: str = "sweep", root: Path | None = None) -> Spec:
    """Check the spec's shape and its keys (values are checked by check())."""
    if not isinstance(data, dict):
        raise ConfigError("sweep spec: expected a mapping")
    unknown = [k for k in data if k not in SPEC_KEYS]
    if unknown:
        raise ConfigError(f"sweep spec: unknown key '{unknown[0]}' (expected {', '.join(SPEC_KEYS)})")
    world = data.get("world")
    if not isinstance(world, str) or not world:
        raise ConfigError("sweep world: expected a world name or a world YAML path")
    world_path = world
    if world.endswith((".yaml", ".yml")) and root is not None and not Path(world).is_absolute():
        world_path = str((root / world).resolve())
    for section in ("base", "grid"):
        if not isinstance(data.get(section) or {}, dict):
            raise ConfigError(f"sweep {section}: expected a mapping of config keys")
    base = {_full_key(k, "base"): v for k, v in _flat(data.get("base") or {}).items()}
    grid = {}
    for k, values in (data.get("grid") or {}).items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"sweep grid: {k}: expected a non-empty list of values")
        if len({json.dumps(v, sort_keys=True, default=str) for v in values}) < len(values):
            raise ConfigError(f"sweep grid: {k}: a value is listed twice")
        grid[_full_key(k, "grid")] = values
    both = set(base) & set(grid)
    if both:
        raise ConfigError(f"sweep spec: {sorted(both)[0]} is in both base and grid")
    return Spec(str(data.get("name") or name), world, base, grid, _seeds(data.get("seeds", 1)),
                world_path, str(data.get("description") or ""))


def load_spec(path: str | Path) -> Spec:
    path = Path(path)
    return parse_spec(config.read_yaml(path), name=path.stem, root=path.parent.resolve())


def preset(name: str) -> Spec:
    path = preset_path(name)
    if not path.is_file():
        raise ConfigError(f"unknown preset '{name}' (known: {', '.join(preset_names())})")
    return parse_spec(yaml.safe_load(path.read_text()), name=name)


def with_seeds(spec: Spec, n: int | None) -> Spec:
    return spec if n is None else dataclasses.replace(spec, seeds=_seeds(n))


# ---------------------------------------------------------------- runs

def _slug(value: Any) -> str:
    return re.sub(r"[^A-Za-z0-9.+-]+", "", str(value))[:20]


def run_id(world: str, params: dict[str, Any], grid: dict[str, Any], seed: int) -> str:
    """Readable grid values and seed, then a hash of everything the run sets (stable across
    processes and machines), so a changed base makes new runs instead of reusing old ones."""
    digest = hashlib.sha1(json.dumps({"world": world, "params": params}, sort_keys=True,
                                     default=str).encode()).hexdigest()[:10]
    words = [f"{k.rsplit('.', 1)[-1]}-{_slug(v)}" for k, v in grid.items()] + [f"seed-{seed}"]
    return f"{'_'.join(words)[:80]}_{digest}"


def points(spec: Spec) -> list[Point]:
    out = []
    for values in itertools.product(*spec.grid.values()):
        grid = dict(zip(spec.grid, values))
        for seed in spec.seeds:
            params = {**spec.base, **grid, "run.seed": seed}
            label = ", ".join(f"{k}={v}" for k, v in {**grid, "seed": seed}.items())
            out.append(Point(run_id(spec.world, params, grid, seed), params, label))
    return out


def check(spec: Spec) -> list[Point]:
    """Load every run's config and check the files it loads before anything runs: a bad key,
    value, model or robot file fails the whole sweep with one line naming it. A layout one seed
    cannot build (e.g. targets that do not fit) fails that run only, recorded in failed.json."""
    from testbed import preflight

    pts = points(spec)
    for p in pts:
        try:
            preflight.check_files(config.load(spec.world_path, overrides=p.params))
        except ConfigError as e:
            raise ConfigError(f"sweep {spec.name} ({p.label}): {e}") from None
    return pts


def _record_failure(task: dict, error: BaseException) -> dict:
    run_dir = Path(task["dir"])
    run_dir.mkdir(parents=True, exist_ok=True)  # a task lost before it started has no folder yet
    msg = " ".join(f"{type(error).__name__}: {error}".split())  # one line
    write_json(run_dir / FAILED, {"error": msg, "traceback": traceback.format_exc()})
    return read_run(run_dir)


STEP_EVERY = 5   # steps between progress reports of a run in another process


def run_one(task: dict, steps=None) -> dict:
    """The worker: run one point into its folder and return its table row. A run that raises
    is recorded in failed.json; only an interrupt escapes. steps: a mapping (a callable's
    __setitem__ target, local or a multiprocessing proxy) that gets run id -> step as it runs."""
    from testbed.runner import run_to_dir

    run_dir = Path(task["dir"])
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / FAILED).unlink(missing_ok=True)
    write_json(run_dir / PARAMS, {"id": task["id"], "world": task["world"], "params": task["params"]})
    try:
        cfg = config.load(task["world"], overrides=task["params"])
        report = None
        if steps is not None:
            def report(step, _delivered, _targets):
                if step % STEP_EVERY == 0 or step == 1:
                    steps[task["id"]] = step
            steps[task["id"]] = 0
        run_to_dir(cfg, run_dir, progress=report, plot=task.get("plot", True))
    except Exception as e:  # noqa: BLE001 - any failure of one run is data, not the end of the sweep
        return _record_failure(task, e)
    return read_run(run_dir)


# ---------------------------------------------------------------- executors

@contextmanager
def _single_threaded_env():
    """Spawned workers inherit os.environ at start: set the thread limits only around the pool."""
    old = {k: os.environ.get(k) for k in THREAD_ENV}
    os.environ.update(THREAD_ENV)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_local(tasks: list[dict], workers: int | None, on_done: Callable[[dict], None], bar=None) -> None:
    """workers <= 1: in this process, one after another. Otherwise a process pool; 'spawn'
    because pybullet and torch do not survive a fork of a process that already loaded them.
    bar: a _Progress whose `steps` the runs report their step to (only when it shows)."""
    showing = bar is not None and bar.bar is not None
    if (workers or 1) <= 1:
        for t in tasks:
            on_done(run_one(t, bar.steps if showing else None))
        return
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = multiprocessing.get_context("spawn")
    with _single_threaded_env(), (ctx.Manager() if showing else contextlib.nullcontext()) as manager:
        steps = manager.dict() if showing else None
        pool = ProcessPoolExecutor(workers, mp_context=ctx)
        try:
            futures = {pool.submit(run_one, t, steps): t for t in tasks}
            pending = set(futures)
            while pending:
                done, pending = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
                if showing:
                    bar.show(dict(steps))
                for f in done:
                    try:
                        row = f.result()
                    except Exception as e:  # noqa: BLE001 - the worker process itself died
                        row = _record_failure(futures[f], e)
                    if showing:
                        steps.pop(futures[f]["id"], None)
                    on_done(row)
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def probe_address(address: str, timeout_s: float = RAY_PROBE_S) -> None:
    """A TCP connect to HOST:PORT (or ray://HOST:PORT) with a timeout, so that an unreachable
    cluster fails at once and before anything is written; 'auto' is left to Ray."""
    if address in ("auto", "local"):
        return
    host, _, port = address.split("://", 1)[-1].rpartition(":")
    if not host or not port.isdigit():
        raise ConfigError(f"--address {address}: expected HOST:PORT (e.g. 10.0.0.5:6379) or ray://HOST:PORT")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as e:
        raise ConfigError(f"cannot reach the Ray cluster at {address}: {e.strerror or e}") from None


def _init_within(ray, timeout_s: float, **kw) -> None:
    """ray.init in a daemon thread, so that a head which accepts the connection but never
    answers as Ray does fails after timeout_s instead of hanging the sweep."""
    result: dict[str, BaseException] = {}

    def init():
        try:
            ray.init(**kw)
        except BaseException as e:  # noqa: BLE001 - handed to the caller below
            result["error"] = e

    from testbed.sim.quiet import quiet_stderr

    t = threading.Thread(target=init, daemon=True, name="ray-init")
    with quiet_stderr():   # Ray's C++ client logs each retry there; the error comes back as one line
        t.start()
        t.join(timeout_s)
    if t.is_alive():
        raise ConfigError(f"no answer from the Ray cluster at {kw['address']} within {timeout_s:.0f} s")
    if "error" in result:
        msg = " ".join(str(result["error"]).split())[:200]
        raise ConfigError(f"cannot connect to the Ray cluster at {kw['address']}: {msg}") from None


@contextmanager
def ray_session(workers: int | None, address: str | None):
    """Connect to the cluster at address (or start a local Ray of `workers` CPUs) and yield the
    number of runs to keep in flight: workers, else every CPU the cluster has. A Ray already
    initialised by the caller is used as it is."""
    try:
        import ray
    except ImportError:
        raise ConfigError("--executor ray needs ray: pip install 'ray[default]'") from None
    started = not ray.is_initialized()
    if started:
        if address:
            probe_address(address)
        kw: dict[str, Any] = {"log_to_driver": False, "runtime_env": {"env_vars": THREAD_ENV}}
        if address:
            _init_within(ray, RAY_CONNECT_S, address=address, logging_level=logging.ERROR, **kw)
        else:   # a local Ray: nothing to wait for but its start, however slow the machine
            ray.init(num_cpus=workers, include_dashboard=False, **kw)
    try:
        yield workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
    finally:
        if started:
            ray.shutdown()


def run_ray(tasks: list[dict], in_flight: int, on_done: Callable[[dict], None], bar=None) -> None:
    """Ray tasks calling the same worker, at most in_flight of them submitted at a time (so
    --workers caps a cluster too). With an address the nodes need testbed installed and the
    sweep folder on a shared file system."""
    import ray

    remote = ray.remote(num_cpus=1)(run_one)
    queue = list(tasks)
    pending: dict[Any, dict] = {}
    while queue or pending:
        while queue and len(pending) < in_flight:
            task = queue.pop(0)
            pending[remote.remote(task)] = task
        if bar is not None:
            bar.show({t["id"]: None for t in pending.values()})   # in flight; their steps stay remote
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            task = pending.pop(ref)
            try:
                row = ray.get(ref)
            except Exception as e:  # noqa: BLE001 - the Ray worker died or the task was lost
                row = _record_failure(task, e)
            on_done(row)


# ---------------------------------------------------------------- the sweep

def package_meta() -> dict:
    from testbed.provenance import dist_version, git_output

    return {"package": "testbed", "version": dist_version("testbed"), "git_commit": git_output("rev-parse", "HEAD")}


FINGERPRINTED = (".py", ".yaml", ".urdf", ".pth", ".pt")


def code_fingerprint(world_path: str | Path | None = None) -> str:
    """sha1 of what decides a run's results besides its parameters: the package's sources,
    shipped worlds, robots and weights, and the sweep's world file. A run's id hashes its
    parameters only, so without this a rerun into an old folder would keep results made by
    other code and call them done."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha1()
    files = sorted(f for f in root.rglob("*") if f.suffix in FINGERPRINTED and "__pycache__" not in f.parts)
    if world_path is not None and Path(world_path).is_file():
        files.append(Path(world_path))
    for f in files:
        h.update(str(f.relative_to(root) if f.is_relative_to(root) else f.name).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _check_same_code(out: Path, fingerprint: str, allow_other_code: bool) -> None:
    """Refuse to resume a folder whose finished runs were made by other code."""
    meta = out / "meta.json"
    if allow_other_code or not meta.is_file():
        return
    try:
        old = json.loads(meta.read_text()).get("code_fingerprint")
    except (OSError, ValueError):
        return
    finished = any(run_status(d) == "ok" for d in (out / "runs").iterdir()) if (out / "runs").is_dir() else False
    if old != fingerprint and finished:   # None: made before fingerprints were recorded
        raise ConfigError(f"{out} holds runs made by other code (code {old or 'unrecorded'}, now {fingerprint}): "
                          "give a new --out, or --allow-other-code to keep them and run only the missing ones")


class _Progress:
    """On a terminal, a tqdm bar of runs (done, failed, time left) naming the runs in progress
    and their step; silent otherwise. Runs in this process write their step into `steps`."""

    def __init__(self, total: int, done: int, enabled: bool):
        self.failed = 0
        self.bar = None
        self.steps: dict[str, int | None] = {}
        if enabled and progress.on_terminal():
            self.bar = progress.new_bar(total=total, initial=done, unit="run", desc="sweep")
            self.steps = _Redraw(self)

    def show(self, running: dict[str, int | None]) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(progress.sweep_postfix(self.failed, running), refresh=True)

    def __call__(self, row: dict) -> None:
        self.failed += row["status"] == "failed"
        if isinstance(self.steps, _Redraw):
            self.steps.clear()
        if self.bar is not None:
            self.bar.set_postfix_str(progress.sweep_postfix(self.failed, {}), refresh=False)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class _Redraw(dict):
    """The steps of the run in this process: every report redraws the bar."""

    def __init__(self, owner: _Progress):
        super().__init__()
        self.owner = owner

    def __setitem__(self, key, value):
        super().__setitem__(key, value)
        self.owner.show(dict(self))


def collect(out: Path, pts: list[Point]) -> list[dict]:
    """The sweep's rows, read back from the run folders (the folders are the truth)."""
    rows = []
    for p in pts:
        rows.append({**read_run(out / "runs" / p.id), "id": p.id, **p.params})
    write_table(rows, out / "results.parquet")
    return rows


def run_sweep(spec: Spec, out: str | Path, workers: int | None = None, executor: str = "local",
              address: str | None = None, progress: bool = True, plot: bool = True,
              allow_other_code: bool = False) -> dict:
    """Validate every run, then run those without metrics.json; returns counts and the rows.
    A folder whose finished runs were made by other code is refused unless allow_other_code."""
    if executor not in EXECUTORS:
        raise ConfigError(f"unknown executor '{executor}' (expected {', '.join(EXECUTORS)})")
    if address and executor != "ray":
        raise ConfigError("--address is a Ray cluster's: use it with --executor ray")
    from testbed import preflight

    pts = check(spec)
    preflight.check_out_dir(out)
    out = Path(out).resolve()
    fingerprint = code_fingerprint(spec.world_path)
    _check_same_code(out, fingerprint, allow_other_code)
    with (ray_session(workers, address) if executor == "ray" else contextlib.nullcontext(workers or 1)) as cap:
        (out / "runs").mkdir(parents=True, exist_ok=True)   # only once the cluster answered
        write_atomic(out / "sweep.yaml", yaml.safe_dump(spec.resolved(), sort_keys=False))
        write_json(out / "meta.json", {**package_meta(), "code_fingerprint": fingerprint,
                                       "date": _dt.datetime.now(_dt.timezone.utc).isoformat(),
                                       "executor": executor, "workers": cap, "address": address,
                                       "name": spec.name, "runs": len(pts)})
        todo = [{"id": p.id, "dir": str(out / "runs" / p.id), "world": spec.world_path,
                 "params": p.params, "plot": plot}
                for p in pts if run_status(out / "runs" / p.id) != "ok"]
        bar = _Progress(len(pts), len(pts) - len(todo), progress)
        try:
            if executor == "ray":
                run_ray(todo, cap, bar, bar if bar.bar is not None else None)
            else:
                run_local(todo, cap, bar, bar)
        finally:
            bar.close()
            rows = collect(out, pts)
    status = [r["status"] for r in rows]
    return {"out": out, "runs": len(pts), "skipped": len(pts) - len(todo), "ok": status.count("ok"),
            "failed": status.count("failed"), "rows": rows}
