"""The `testbed` command line. Heavy modules (pybullet, torch, open3d) are imported inside
the commands, so `testbed --help` stays fast."""
from __future__ import annotations

import datetime as _dt
import json
import os
import sys
from pathlib import Path

import click

from testbed.config import MODES, ConfigError


class UserError(Exception):
    """A problem the user can fix; printed as one line, exit 2."""


def fail(msg: str, code: int = 2):
    click.echo(f"testbed: error: {msg}", err=True)
    sys.exit(code)


def load_config(world: str, config_files, overrides, **run):
    from testbed import config

    return config.load(world, list(config_files), list(overrides), **run)


def progress_bar(total_steps: int, label: str):
    """A tqdm bar on a terminal, nothing otherwise. Returns (callback, close)."""
    if not sys.stderr.isatty():
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(total=total_steps, desc=label, unit="step", leave=False, dynamic_ncols=True)

    def update(step, delivered, targets):
        bar.n = step
        bar.set_postfix_str(f"delivered {delivered}/{targets}", refresh=False)
        bar.refresh()

    return update, bar.close


SUMMARY_KEYS = ["world", "mode", "perception", "robots", "seed", "completed", "steps", "targets_delivered",
                "targets_total", "distance_m", "comm_bits", "comm_latency_steps", "comm_dropped", "comm_lost",
                "ate_ekf_m", "ate_dead_reckoning_m", "ate_odom_m", "wall_s"]


def _shown(v) -> str:
    if isinstance(v, dict):   # by kind or reason: "raw 7, status 6"
        return ", ".join(f"{k} {x:g}" for k, x in v.items()) or "none"
    if isinstance(v, float):
        return f"{v:.3f}" if abs(v) < 1e4 else f"{v:.4g}"
    return str(v)


def print_summary(metrics: dict, out: Path) -> None:
    rows = [(k, metrics[k]) for k in SUMMARY_KEYS if k in metrics]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        click.echo(f"  {k:<{width}}  {_shown(v)}")
    click.echo(f"  {'output':<{width}}  {out}")


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="testbed")
def cli():
    """testbed: multi-robot search and transport in PyBullet, semantic vs raw communication."""


@cli.command()
def worlds():
    """List the shipped worlds."""
    from testbed import config
    from testbed.worlds_index import shipped

    for name, path in sorted(shipped().items()):
        w = config.read_yaml(path).get("world", {})
        size = w.get("size", ["?", "?"])
        n = w.get("targets", {}).get("count", "?")
        click.echo(f"{name:<12} {size[0]} x {size[1]} m, {n} targets   {path}")


def common_run_options(f):
    opts = [
        click.option("--mode", type=click.Choice(MODES), default=None, help="communication mode"),
        click.option("--robots", type=int, default=None, help="team size (1-12)"),
        click.option("--seed", type=int, default=None),
        click.option("--steps", "max_steps", type=int, default=None, help="maximum steps"),
        click.option("--perception", type=click.Choice(["realistic", "ideal"]), default=None,
                     help="ideal: ground-truth pose and segmentation (ablation)"),
        click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
                     help="override any config key, e.g. --set noise.scale=2 (repeatable)"),
        click.option("--config", "config_files", multiple=True, type=click.Path(),
                     help="partial YAML layered over the world's defaults (repeatable)"),
    ]
    for o in reversed(opts):
        f = o(f)
    return f


def resolve(world, mode, robots, seed, max_steps, perception, overrides, config_files, profile=None):
    overrides = list(overrides)
    if perception:
        overrides.append(f"perception.mode={perception}")
    return load_config(world, config_files, overrides, mode=mode, robots=robots, seed=seed,
                       max_steps=max_steps, profile=profile)


@cli.command()
@click.argument("world")
@common_run_options
@click.option("--out", type=click.Path(), default=None, help="output folder (default runs/<world>-<mode>-<time>)")
@click.option("--profile", is_flag=True, default=None, help="time every stage")
@click.option("--no-plot", is_flag=True, help="skip the trajectory plot")
@click.option("--json", "as_json", is_flag=True, help="print metrics.json instead of the summary")
@click.option("--record", is_flag=True, help="also write episode.rrd, a Rerun recording (open it with `rerun`)")
def run(world, mode, robots, seed, max_steps, perception, overrides, config_files, out, profile, no_plot, as_json,
        record):
    """Run one episode in WORLD (a shipped name or a YAML path)."""
    from testbed.runner import run_to_dir
    from testbed.viz.record import INSTALL_HINT, rerun_missing

    if record and rerun_missing():
        raise UserError(INSTALL_HINT)
    cfg = resolve(world, mode, robots, seed, max_steps, perception, overrides, config_files, profile)
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = Path(out or f"runs/{cfg.world.name}-{cfg.run.mode}-{stamp}")
    update, close = progress_bar(cfg.run.max_steps, f"{cfg.world.name}/{cfg.run.mode}")
    try:
        metrics = run_to_dir(cfg, out, progress=update, plot=not no_plot, record=record)
    finally:
        close()
    if as_json:
        click.echo(json.dumps(metrics, indent=2))
    else:
        print_summary(metrics, out)


@cli.command()
@click.argument("run_dir", type=click.Path(exists=True, file_okay=False))
@click.option("--run", "run_id", default=None, help="in a sweep folder: the id of the run to replay (DIR/runs/ID)")
@click.option("--out", type=click.Path(dir_okay=False), default=None,
              help="write a top-down video FILE.mp4 instead of the Rerun recording")
@click.option("--fps", type=click.FloatRange(min=0, min_open=True), default=None,
              help="video frames per simulated second, poses interpolated [default: one frame per step]")
@click.option("--frame-png", type=click.Path(dir_okay=False), default=None,
              help="write one top-down frame as a PNG instead (the last step, or --frame-step)")
@click.option("--frame-step", type=click.IntRange(min=1), default=None, help="the step --frame-png draws")
@click.option("--rrd", type=click.Path(dir_okay=False), default=None,
              help="where the recording goes [default: RUN_DIR/episode.rrd, kept if it was recorded live]")
def replay(run_dir, run_id, out, fps, frame_png, frame_step, rrd):
    """Replay a finished run: episode.rrd from its tables, a top-down video, or one frame."""
    from testbed.viz.run_tables import RunFolderError, RunTables, resolve_run_dir

    if out and Path(out).suffix.lower() != ".mp4":
        raise UserError(f"--out {out}: the video is written as .mp4")
    if frame_png and Path(frame_png).suffix.lower() != ".png":
        raise UserError(f"--frame-png {frame_png}: give a .png file")
    if frame_step is not None and not frame_png:
        raise UserError("--frame-step goes with --frame-png")
    if fps is not None and not out:
        raise UserError("--fps goes with --out FILE.mp4")
    try:
        folder = resolve_run_dir(Path(run_dir), run_id)
    except RunFolderError as e:
        raise UserError(str(e)) from None
    run = RunTables.load(folder)
    if frame_step is not None and frame_step > int(run.steps[-1]):
        raise UserError(f"--frame-step {frame_step}: the run has {int(run.steps[-1])} steps")
    if out or frame_png:
        from testbed.viz import video

        for target in filter(None, (out, frame_png)):
            Path(target).parent.mkdir(parents=True, exist_ok=True)
        if out:
            n = video.write_video(run, Path(out), fps)
            click.echo(f"{out}: {n} frames")
        if frame_png:
            step = video.write_frame(run, Path(frame_png), frame_step)
            click.echo(f"{frame_png}: step {step}")
        return
    from testbed.viz.record import INSTALL_HINT, RRD_FILE, rerun_missing

    path = Path(rrd) if rrd else folder / RRD_FILE
    if rrd is None and path.exists():
        click.echo(f"{path}: recorded live, kept (--rrd FILE writes a replay of the tables elsewhere)")
        return
    if rerun_missing():
        raise UserError(INSTALL_HINT.replace("--record", "replay"))
    from testbed.viz.replay import write_rrd

    path.parent.mkdir(parents=True, exist_ok=True)
    click.echo(f"{write_rrd(run, path)}: open it with `rerun {path}`")


def print_sweep(summary: dict) -> None:
    click.echo(f"  runs {summary['runs']}: {summary['ok']} finished, {summary['failed']} failed, "
               f"{summary['skipped']} already done before")
    click.echo(f"  results  {summary['out'] / 'results.parquet'}")
    for r in summary["rows"]:
        if r["status"] == "failed":
            click.echo(f"  failed   {r['id']}: {r['error']}", err=True)


@cli.command()
@click.argument("spec", required=False, type=click.Path())
@click.option("--preset", default=None, help="a shipped sweep instead of SPEC: pose-noise, team-size, bandwidth, loss, loss30, paper, "
              "alignment, alignment-floor, kill, blackout")
@click.option("--out", type=click.Path(), default=None, help="sweep folder (default sweeps/<name>)")
@click.option("--workers", type=click.IntRange(min=1), default=None, help="parallel runs (local default 1; ray: all CPUs)")
@click.option("--executor", type=click.Choice(["local", "ray"]), default="local")
@click.option("--address", default=None, help="Ray cluster address (default: start a local Ray)")
@click.option("--seeds", type=click.IntRange(min=1), default=None, help="use seeds 0..N-1 instead of the spec's")
@click.option("--allow-other-code", is_flag=True, help="resume a folder whose finished runs other code made")
def sweep(spec, preset, out, workers, executor, address, seeds, allow_other_code):
    """Run a parameter sweep from a SPEC YAML or a --preset; rerun to resume."""
    from testbed.experiments import sweep as sw

    if (spec is None) == (preset is None):
        raise UserError("give a sweep SPEC file or --preset NAME (one of them)")
    s = sw.with_seeds(sw.preset(preset) if preset else sw.load_spec(spec), seeds)
    summary = sw.run_sweep(s, Path(out or f"sweeps/{s.name}"), workers=workers, executor=executor, address=address,
                           allow_other_code=allow_other_code)
    print_sweep(summary)
    if summary["failed"]:
        fail(f"{summary['failed']} of {summary['runs']} runs failed (status=failed in results.parquet)", 1)


@cli.command()
@click.argument("dirs", nargs=-1, required=True, type=click.Path(exists=True, file_okay=False))
@click.option("--out", type=click.Path(), default=None, help="report folder (default DIR/report of the first DIR)")
def report(dirs, out):
    """Write an HTML report of run and sweep folders."""
    from testbed import preflight
    from testbed.report.html import build

    out = Path(out or Path(dirs[0]) / "report")
    preflight.check_out_dir(out)
    click.echo(build(list(dirs), out))


@cli.command()
@click.option("--out", type=click.Path(), default="sweeps/paper", show_default=True)
@click.option("--workers", type=click.IntRange(min=1), default=None, help="parallel runs")
@click.option("--seeds", type=click.IntRange(min=1), default=None, help="seeds 0..N-1 (default 0-4)")
@click.option("--perception", type=click.Choice(["ideal", "realistic"]), default="ideal", show_default=True,
              help="ideal: true pose, as the paper's robots; realistic: estimated pose, noisy sensing")
@click.option("--bounds", is_flag=True,
              help="also run the oracle (perfect channel) and none (no radio) modes on the same seeds")
@click.option("--allow-other-code", is_flag=True, help="resume a folder whose finished runs other code made")
def reproduce(out, workers, seeds, perception, bounds, allow_other_code):
    """Run the paper's comparison (warehouse, 4 and 6 robots, semantic vs raw) and report it."""
    from testbed.experiments.reproduce import reproduce as run_paper

    summary, page, table = run_paper(out, workers=workers, seeds=seeds, perception=perception,
                                     allow_other_code=allow_other_code, bounds=bounds)
    print_sweep(summary)
    click.echo(f"  report   {page}\n\n{table}")


class BenchGroup(click.Group):
    """`testbed bench [WORLD] [options]` times an episode, options before or after WORLD as
    before; `testbed bench perception ...` times the perception stages. A subcommand name in
    first place is handed, with everything after it, to the subcommand (the group's WORLD
    argument and options would swallow it)."""
    allow_interspersed_args = True

    def parse_args(self, ctx, args):
        if args and args[0] in self.commands:
            args = ["warehouse", "--", *args]
        return super().parse_args(ctx, args)


def robot_counts(ctx, param, value: str) -> list[int]:
    """'6' or '2,4,6,8,12': team sizes, each 1 to 12."""
    try:
        counts = [int(v) for v in value.split(",") if v.strip()]
    except ValueError:
        raise click.BadParameter(f"expected a team size or a comma-separated list of them, got {value!r}") from None
    if not counts or any(not 1 <= n <= 12 for n in counts):
        raise click.BadParameter(f"team sizes must be 1 to 12, got {value!r}")
    return counts


@cli.group(cls=BenchGroup, invoke_without_command=True, subcommand_metavar="[perception|memory ...]")
@click.argument("world", default="warehouse")
@click.option("--robots", default="6", callback=robot_counts, metavar="N[,N...]",
              help="team size; several (2,4,6,8,12) print a scaling table, one episode each")
@click.option("--mode", type=click.Choice(MODES), default="semantic")
@click.option("--perception", type=click.Choice(["realistic", "ideal"]), default="realistic")
@click.option("--steps", type=int, default=60)
@click.option("--seed", type=int, default=0)
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE")
@click.option("--json", "as_json", is_flag=True, help="print the figures as JSON")
@click.pass_context
def bench(ctx, world, robots, mode, perception, steps, seed, overrides, as_json):
    """Time a fixed scenario stage by stage (real-time factor, memory, pipeline / render);
    with several team sizes (--robots 2,4,6,8,12), a scaling table.

    `testbed bench perception` instead times render, edges, anchors and detection per image;
    `testbed bench memory` follows memory over a long episode."""
    if ctx.invoked_subcommand is not None:
        return
    from testbed.benchmarks.speed import format_bench, format_scaling, run_bench, run_scaling

    load_config(world, (), overrides, mode=mode, robots=max(robots), seed=seed, max_steps=steps)  # bad input: before any run
    if len(robots) > 1:
        r = run_scaling(world, robots, mode, perception, steps, seed, overrides)
        click.echo(json.dumps(r, indent=2) if as_json else format_scaling(r))
        return
    r = run_bench(world, robots[0], mode, perception, steps, seed, overrides)
    click.echo(json.dumps(r, indent=2) if as_json else format_bench(r))


@bench.command("perception")
@click.argument("world", default="warehouse")
@click.option("--robots", type=click.IntRange(1, 12), default=6, show_default=True, help="images per batch")
@click.option("--poses", type=click.IntRange(1), default=4, show_default=True, help="sets of random robot poses")
@click.option("--repeats", type=click.IntRange(1), default=5, show_default=True, help="timings per image and stage")
@click.option("--edge-size", type=click.IntRange(16), default=256, show_default=True,
              help="square input of the timed edge inference (besides the camera's resolution)")
@click.option("--seed", type=int, default=0)
@click.option("--threads", type=click.IntRange(1), default=None,
              help="torch threads for the edge network [default: every core of this machine; "
                   "episodes use run.threads, 1 unless set, since sweeps run one per core]")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="e.g. perception.edge_model=small")
@click.option("--out", type=click.Path(dir_okay=False), default=None, help="also write the figures as JSON")
@click.option("--json", "as_json", is_flag=True, help="print the figures as JSON")
def bench_perception(world, robots, poses, repeats, edge_size, seed, threads, overrides, out, as_json):
    """Per-image cost of render, edges, anchors and detection, single and batched across robots."""
    from testbed.benchmarks.speed import format_perception_bench, run_perception_bench

    overrides = list(overrides)
    if threads is not None or not any(o.startswith("run.threads=") for o in overrides):
        overrides.append(f"run.threads={threads or os.cpu_count() or 1}")
    r = run_perception_bench(world, robots, poses, repeats, seed, edge_size, overrides)
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(json.dumps(r, indent=2) + "\n")
    click.echo(json.dumps(r, indent=2) if as_json else format_perception_bench(r))


@bench.command("memory")
@click.argument("world", default="warehouse")
@click.option("--robots", type=click.IntRange(1, 12), default=6, show_default=True)
@click.option("--mode", type=click.Choice(MODES), default="semantic", show_default=True)
@click.option("--steps", type=click.IntRange(2), default=1000, show_default=True,
              help="steps to run (the episode goes on after the last delivery)")
@click.option("--every", type=click.IntRange(1), default=50, show_default=True, help="sample every this many steps")
@click.option("--baseline", type=click.IntRange(1), default=100, show_default=True,
              help="growth is measured from this step on")
@click.option("--seed", type=int, default=0)
@click.option("--heap", is_flag=True, help="also trace the Python heap (tracemalloc: slow) and list what grew")
@click.option("--trim/--no-trim", default=True, show_default=True,
              help="also measure RSS after malloc_trim (memory live, not kept by the allocator) and judge on it")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="e.g. perception.mode=ideal")
@click.option("--out", type=click.Path(dir_okay=False), default=None, help="also write the figures as JSON")
@click.option("--json", "as_json", is_flag=True, help="print the figures as JSON")
def bench_memory(world, robots, mode, steps, every, baseline, seed, heap, trim, overrides, out, as_json):
    """Memory over one long episode: RSS every --every steps, the sizes of what could grow,
    and whether anything grows after step --baseline beyond the scene's bounded size."""
    from testbed.benchmarks.memory import format_memory_bench, run_memory_bench

    if baseline >= steps:
        raise click.UsageError(f"--baseline {baseline} must come before the last step ({steps})")
    r = run_memory_bench(world, robots, mode, steps, every, seed, overrides, heap, baseline, trim)
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(json.dumps(r, indent=2) + "\n")
    click.echo(json.dumps(r, indent=2) if as_json else format_memory_bench(r))


def _register_commands_from_modules() -> None:
    """Commands defined in their own modules (cheap to import: click only)."""
    from testbed.cli import edges_cmd, localize_cmd

    cli.add_command(edges_cmd.edges)
    cli.add_command(localize_cmd.localize)


_register_commands_from_modules()


def main(argv=None):
    try:
        cli.main(args=argv, prog_name="testbed", standalone_mode=False)
    except click.exceptions.Abort:
        fail("interrupted", 130)
    except KeyboardInterrupt:
        fail("interrupted: nothing was lost; the unfinished run has no metrics.json", 130)
    except click.UsageError as e:
        fail(e.format_message())
    except click.ClickException as e:
        fail(e.format_message(), e.exit_code)
    except (ConfigError, UserError) as e:
        fail(str(e))
    except BrokenPipeError:
        sys.exit(0)
    except NotImplementedError as e:
        fail(str(e))
    return 0


if __name__ == "__main__":
    main()
