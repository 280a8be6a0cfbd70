"""The `testbed` command line. Heavy modules (pybullet, torch, open3d) are imported inside
the commands, so `testbed --help` stays fast."""
from __future__ import annotations

import datetime as _dt
import json
import os
import sys
from pathlib import Path

import click

from testbed import plugins
from testbed.config import ConfigError, RunConfig
from testbed.experiments.preset_index import preset_info, preset_names


class UserError(Exception):
    """A problem the user can fix; printed as one line, exit 2."""


def fail(msg: str, code: int = 2):
    click.echo(f"testbed: error: {msg}", err=True)
    sys.exit(code)


class ModeName(click.ParamType):
    """A run mode: a built-in name, an installed plugin's name or package.module:Class."""
    name = "MODE"

    def convert(self, value, param, ctx):
        why = plugins.MODES.problem(value)
        return self.fail(why, param, ctx) if why else value


MODE = ModeName()
MODE_HELP = f"run mode: {', '.join(plugins.MODES.names())} or package.module:Class"


def load_config(world: str, config_files, overrides, **run):
    from testbed import config

    return config.load(world, list(config_files), list(overrides), **run)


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


@click.group(context_settings={"help_option_names": ["-h", "--help"], "show_default": True})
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


def _world_default(key: str) -> str:
    """--help's default of a run option left to the world's config: the built-in value."""
    return f"the world's run.{key}, else {RunConfig.model_fields[key].default}"


def _compact(value) -> str:
    """A default as YAML would take it: lists and flags as JSON, text as it is."""
    return value if isinstance(value, str) else json.dumps(value, separators=(", ", ": "))


@cli.command("config")
@click.argument("prefix", required=False, default="")
@click.option("--world", default=None, show_default="the built-in defaults",
              help="show the values this world (a shipped name or a YAML path) resolves to")
def config_cmd(prefix, world):
    """List the config keys at or below PREFIX (e.g. noise, channel.loss): type, default, meaning.
    Any key can be set with `--set KEY=VALUE` or in a --config YAML."""
    from testbed import config as config_mod
    from testbed.config_index import matching

    found = matching(config_mod.Config, prefix)
    if not found:
        near = config_mod.suggest(prefix.strip(".").split("."))
        raise UserError(f"no config key at or below '{prefix}'" + (f" (did you mean {near}?)" if near else ""))
    values = None
    if world:
        values = config_mod.load(world).model_dump(mode="json")
    for k in found:
        value = k.default
        if values is not None:
            value = values
            for part in k.path.split("."):
                value = value[part]
        click.echo(f"{k.path}  {k.type}  [default: {_compact(value)}]")
        if k.description:
            click.echo(f"    {k.description}")


def common_run_options(f):
    opts = [
        click.option("--mode", type=MODE, default=None, help=MODE_HELP,
                     show_default=_world_default("mode")),
        click.option("--robots", type=int, default=None, help="team size (1-12)",
                     show_default=_world_default("robots")),
        click.option("--seed", type=int, default=None, show_default=_world_default("seed"),
                     help="fixes the world layout, sensor noise and channel draws"),
        click.option("--steps", "max_steps", type=int, default=None, help="maximum steps",
                     show_default=_world_default("max_steps")),
        click.option("--perception", type=click.Choice(["realistic", "ideal"]), default=None,
                     show_default="the world's perception.mode, else realistic",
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
@click.option("--out", type=click.Path(), default=None, show_default="runs/<world>-<mode>-<time>", help="output folder")
@click.option("--profile", is_flag=True, default=None, show_default=False, help="time every stage")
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
    mode_tag = cfg.run.mode.rsplit(":", 1)[-1]   # package.module:Class -> Class: no colon in the folder
    out = Path(out or f"runs/{cfg.world.name}-{mode_tag}-{stamp}")
    from testbed.progress import episode_bar

    update, close = episode_bar(cfg.run.max_steps, f"{cfg.world.name}/{cfg.run.mode}")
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
@click.option("--run", "run_id", default=None, show_default="none: RUN_DIR is a run folder",
              help="in a sweep folder: the id of the run to replay (DIR/runs/ID)")
@click.option("--out", type=click.Path(dir_okay=False), default=None, show_default="no video",
              help="write a top-down video FILE.mp4 instead of the Rerun recording")
@click.option("--fps", type=click.FloatRange(min=0, min_open=True), default=None,
              help="video frames per simulated second, poses interpolated [default: one frame per step]")
@click.option("--frame-png", type=click.Path(dir_okay=False), default=None, show_default="no frame",
              help="write one top-down frame as a PNG instead (the last step, or --frame-step)")
@click.option("--frame-step", type=click.IntRange(min=1), default=None, show_default="the last step",
              help="the step --frame-png draws")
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


def print_presets() -> None:
    infos = [preset_info(n) for n in preset_names()]
    width = max(len(i.name) for i in infos)
    for i in infos:
        click.echo(f"{i.name:<{width}}  {i.runs:>3} runs  {i.world:<10} {i.description}")


@cli.command()
@click.argument("spec", required=False, type=click.Path())
@click.option("--preset", type=click.Choice(preset_names()), default=None,
              show_default="none: give SPEC", help="a shipped sweep instead of SPEC (see --list-presets)")
@click.option("--list-presets", is_flag=True, help="list the shipped presets (name, runs, world, what they study) and exit")
@click.option("--dry-run", is_flag=True,
              help="print the runs, the grid and an estimate of the CPU time; run and write nothing")
@click.option("--out", type=click.Path(), default=None, show_default="sweeps/<name>", help="sweep folder")
@click.option("--workers", type=click.IntRange(min=1), default=None, show_default="local: 1; ray: all CPUs",
              help="most runs at once, on a Ray cluster too")
@click.option("--executor", type=click.Choice(["local", "ray"]), default="local",
              help="local: processes on this machine; ray: Ray tasks, on a cluster with --address")
@click.option("--address", default=None, show_default="start a local Ray",
              help="Ray cluster address HOST:PORT (implies --executor ray)")
@click.option("--seeds", type=click.IntRange(min=1), default=None, show_default="the spec's",
              help="use seeds 0..N-1 instead of the spec's")
@click.option("--allow-other-code", is_flag=True, help="resume a folder whose finished runs other code made")
def sweep(spec, preset, list_presets, dry_run, out, workers, executor, address, seeds, allow_other_code):
    """Run a parameter sweep from a SPEC YAML or a --preset; rerun to resume."""
    if list_presets:
        print_presets()
        return
    from testbed.experiments import sweep as sw

    if (spec is None) == (preset is None):
        raise UserError("give a sweep SPEC file or --preset NAME (one of them)")
    if address:
        executor = "ray"
    s = sw.with_seeds(sw.preset(preset) if preset else sw.load_spec(spec), seeds)
    out = Path(out or f"sweeps/{s.name}")
    if dry_run:
        from testbed.experiments.plan import describe

        click.echo(describe(s, out, workers, executor))
        return
    summary = sw.run_sweep(s, out, workers=workers, executor=executor, address=address,
                           allow_other_code=allow_other_code)
    print_sweep(summary)
    if summary["failed"]:
        fail(f"{summary['failed']} of {summary['runs']} runs failed (status=failed in results.parquet)", 1)


@cli.command()
@click.argument("dirs", nargs=-1, required=True, type=click.Path(exists=True, file_okay=False))
@click.option("--out", type=click.Path(), default=None, show_default="DIR/report of the first DIR",
              help="report folder")
def report(dirs, out):
    """Write an HTML report of run and sweep folders."""
    from testbed import preflight
    from testbed.report.html import build

    out = Path(out or Path(dirs[0]) / "report")
    preflight.check_out_dir(out)
    click.echo(build(list(dirs), out))


@cli.command()
@click.option("--out", type=click.Path(), default="sweeps/paper", show_default=True, help="sweep folder")
@click.option("--workers", type=click.IntRange(min=1), default=None, show_default="1", help="parallel runs")
@click.option("--seeds", type=click.IntRange(min=1), default=None, show_default="0-4",
              help="use seeds 0..N-1")
@click.option("--perception", type=click.Choice(["ideal", "realistic"]), default="ideal", show_default=True,
              help="ideal: true pose, as the paper's robots; realistic: estimated pose, noisy sensing")
@click.option("--bounds", is_flag=True,
              help="also run the oracle (perfect channel) and none (no radio) modes on the same seeds")
@click.option("--allow-other-code", is_flag=True, help="resume a folder whose finished runs other code made")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="set a config key on every run, e.g. --set channel.backend=ns3 (repeatable; "
                   "not mode, robots, seed or perception.mode)")
def reproduce(out, workers, seeds, perception, bounds, allow_other_code, overrides):
    """Run the paper's comparison (warehouse, 4 and 6 robots, semantic vs raw) and report it."""
    from testbed.experiments.reproduce import reproduce as run_paper

    summary, page, table = run_paper(out, workers=workers, seeds=seeds, perception=perception,
                                     allow_other_code=allow_other_code, bounds=bounds, overrides=overrides)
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
@click.option("--robots", default="6", callback=robot_counts, metavar="N[,N...]", show_default=True,
              help="team size; several (2,4,6,8,12) print a scaling table, one episode each")
@click.option("--mode", type=MODE, default="semantic", help=MODE_HELP)
@click.option("--perception", type=click.Choice(["realistic", "ideal"]), default="realistic",
              help="ideal: ground-truth pose and segmentation")
@click.option("--steps", type=int, default=60, help="steps to time")
@click.option("--seed", type=int, default=0, help="world and noise seed")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="override any config key, e.g. --set noise.scale=2 (repeatable)")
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
@click.option("--seed", type=int, default=0, help="world and pose seed")
@click.option("--threads", type=click.IntRange(1), default=None,
              help="torch threads for the edge network [default: every core of this machine; "
                   "episodes use run.threads, 1 unless set, since sweeps run one per core]")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="e.g. perception.edge_model=small")
@click.option("--out", type=click.Path(dir_okay=False), default=None, show_default="not written",
              help="also write the figures as JSON")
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
@click.option("--robots", type=click.IntRange(1, 12), default=6, show_default=True, help="team size")
@click.option("--mode", type=MODE, default="semantic", show_default=True, help=MODE_HELP)
@click.option("--steps", type=click.IntRange(2), default=1000, show_default=True,
              help="steps to run (the episode goes on after the last delivery)")
@click.option("--every", type=click.IntRange(1), default=50, show_default=True, help="sample every this many steps")
@click.option("--baseline", type=click.IntRange(1), default=100, show_default=True,
              help="growth is measured from this step on")
@click.option("--seed", type=int, default=0, help="world and noise seed")
@click.option("--heap", is_flag=True, help="also trace the Python heap (tracemalloc: slow) and list what grew")
@click.option("--trim/--no-trim", default=True, show_default=True,
              help="also measure RSS after malloc_trim (memory live, not kept by the allocator) and judge on it")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="e.g. perception.mode=ideal")
@click.option("--out", type=click.Path(dir_okay=False), default=None, show_default="not written",
              help="also write the figures as JSON")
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
    except click.exceptions.NoArgsIsHelpError as e:   # bare `testbed` or `testbed edges`: help, exit 0
        click.echo(e.ctx.get_help())
        return 0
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
