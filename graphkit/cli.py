"""The ``graphkit`` command line: run, compare, check, cells, inspect, viz, schema.

Exit codes: 0 success; 1 a cell failed while running; 2 bad input (command line, graph
file, params), reported before anything runs; 3 a needed external program is missing;
130 interrupted by Ctrl-C (after the current cell; stats are still written).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from graphkit.errors import CellFailure, GraphCheckError, GraphkitError, InputError, UsageError
from graphkit.progress import progress_bar

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_MISSING_TOOL, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args: Any, **kwargs: Any):
        kwargs.setdefault("allow_abbrev", False)  # '--frame' must not silently mean --frames
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # argparse's own exit code is 2 too
        self.print_usage(sys.stderr)
        raise UsageError(message)


def _graph_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="CELL.KEY=V",
                   help="override a param (voxel.leaf=0.02) or swap a cell's type "
                        "(voxel.cell=OtherCell); repeatable")
    p.add_argument("--arg", dest="args", action="append", default=[], metavar="NAME=V",
                   help="set a graph argument; repeatable")
    p.add_argument("--allow-import", action="store_true",
                   help="permit 'module:Class' cell references (runs code named by the file)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="graphkit", description="Run and inspect graphkit dataflow graphs.")
    parser.add_argument("--version", action="store_true", help="print the version")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)

    run = sub.add_parser("run", help="check and run a graph file")
    run.add_argument("file")
    _graph_options(run)
    run.add_argument("--frames", type=int, metavar="N", help="stop after N iterations")
    run.add_argument("--live", action="store_true",
                     help="run as on a robot until Ctrl-C: sources feed frames at the "
                     "sensor's pace, the oldest dropped when the graph falls behind; "
                     "drops and end-to-end latency in the stats")
    run.add_argument("--out", metavar="DIR",
                     help="folder every sink writes into (default runs/<graph>-<timestamp>/)")
    run.add_argument("--stats", metavar="FILE", help="write per-cell timing as JSON")
    run.add_argument("--on-error", choices=("stop", "skip"), default="stop",
                     help="a failing cell stops the run (default) or skips the frame")
    run.add_argument("--no-timing", action="store_true", help="do not time cells")
    run.add_argument("--scheduler", choices=("sequential", "threaded", "dask"),
                     default="sequential",
                     help="sequential (default); threaded: branches at once, frames "
                          "pipelined; dask: frames spread over workers")
    run.add_argument("--threads", type=int, metavar="N",
                     help="threaded: size of the thread pool (default one per core)")
    run.add_argument("--queue-size", type=int, default=4, metavar="N",
                     help="threaded: frames a connection holds (default 4)")
    run.add_argument("--queue", dest="queues", action="append", default=[],
                     metavar="CELL.PORT=POLICY",
                     help="threaded: policy of the connection into CELL.PORT, block "
                          "(default) or drop-oldest; repeatable")
    run.add_argument("--trace", metavar="FILE.json",
                     help="write a Chrome trace (Perfetto) with a span per cell call")
    run.add_argument("--tap", dest="taps", action="append", default=[], metavar="CELL.PORT",
                     help="record the values of an output into <out>/taps/CELL.PORT/ "
                          "(PCD, PLY, NPZ, NPY or JSON by type); repeatable")
    run.add_argument("--tap-every", type=int, default=1, metavar="N",
                     help="record every N-th frame (default 1)")
    run.add_argument("--rerun", metavar="FILE.rrd",
                     help="log the tapped edges per frame to a Rerun recording")
    run.add_argument("--mcap", metavar="FILE.mcap",
                     help="record the tapped edges as MCAP (Foxglove schemas) for "
                          "Foxglove and ROS 2 tools")
    run.add_argument("--replay", dest="replays", action="append", default=[],
                     metavar="CELL.PORT=DIR",
                     help="feed CELL.PORT from a tap folder and run only what is "
                          "downstream of it; repeatable")
    run.add_argument("--workers", type=int, metavar="N",
                     help="dask: processes of the local cluster (default 2)")
    run.add_argument("--address", metavar="tcp://HOST:PORT",
                     help="dask: join a running scheduler instead of a local cluster")
    run.add_argument("--quiet", "-q", action="store_true",
                     help="no warnings, progress bar or timing table")
    run.add_argument("--allow-absolute-paths", action="store_true",
                     help="let sinks write outside the output folder")

    compare = sub.add_parser("compare", help="run variants of a graph on the same frames "
                             "and compare their metrics and timings")
    compare.add_argument("file")
    compare.add_argument("--vary", action="append", default=[], metavar="CELL.KEY=A,B",
                         help="one variant per value (segment.cell=A,B or "
                              "segment.min_size=40,60); several multiply; required")
    _graph_options(compare)
    compare.add_argument("--frames", type=int, metavar="N", help="frames per variant "
                         "(default: until the source ends)")
    compare.add_argument("--out", metavar="DIR", help="where compare.json, compare.md, "
                         "compare.png and each variant's outputs (vNN/) go (default "
                         "runs/compare-<graph>-<timestamp>/)")
    compare.add_argument("--metric", metavar="NAME",
                         help="the quality metric to plot against time (default F)")
    compare.add_argument("--scheduler", choices=("sequential", "dask"), default="sequential",
                         help="dask: every variant spread over one cluster's workers")
    compare.add_argument("--workers", type=int, metavar="N",
                         help="dask: processes of the local cluster (default 2)")
    compare.add_argument("--address", metavar="tcp://HOST:PORT",
                         help="dask: a running scheduler instead of a local cluster")
    compare.add_argument("--quiet", "-q", action="store_true", help="no progress lines")

    check = sub.add_parser("check", help="check graph files without running them")
    check.add_argument("files", nargs="+")
    _graph_options(check)

    sub.add_parser("cells", help="list registered cells")
    inspect = sub.add_parser("inspect", help="describe a cell: ports, types, params")
    inspect.add_argument("name")

    viz = sub.add_parser("viz", help="draw a graph as DOT or SVG, or an HTML report")
    viz.add_argument("file")
    viz.add_argument("-o", "--output", help="out.dot, out.svg, out.png")
    viz.add_argument("--html", metavar="REPORT.html",
                     help="one self-contained page: graph, params, timings, data previews")
    viz.add_argument("--run", action="store_true",
                     help="with --html: run the graph first, for timings and data previews")
    viz.add_argument("--frames", type=int, default=5, metavar="N",
                     help="with --run: frames to run and preview (default 5)")
    viz.add_argument("--out", metavar="DIR", help="with --run: where sinks write "
                     "(default a temporary folder)")
    _graph_options(viz)

    sub.add_parser("schema", help="print the JSON Schema of graph files")
    _plugin_commands(sub)
    return parser


def _plugin_commands(sub: Any) -> None:
    """Commands other packages add through the ``graphkit.commands`` entry points: each
    is ``register(subparsers)``, adding a parser whose defaults carry ``handler``."""
    from importlib.metadata import entry_points
    for ep in entry_points(group="graphkit.commands"):
        try:
            ep.load()(sub)
        except Exception as err:  # noqa: BLE001 - a broken plugin must not break graphkit
            print(f"graphkit: warning: command plugin '{ep.name}' failed to load: {err}",
                  file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    opts = None
    try:
        opts = parser.parse_args(argv)
        if opts.version:
            from graphkit import __version__
            print(f"graphkit {__version__}")
            return EXIT_OK
        if not opts.command:
            parser.print_help()
            return EXIT_BAD_INPUT
        _resolve_graph_names(opts)
        handler = COMMANDS.get(opts.command) or opts.handler
        return handler(opts)
    except GraphCheckError as err:
        _print_problems(err.problems, getattr(opts, "file", None))
        return EXIT_BAD_INPUT
    except UsageError as err:
        print(f"graphkit: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except GraphkitError as err:
        from graphkit.viz import MissingToolError
        print(f"graphkit: error: {err}", file=sys.stderr)
        return EXIT_MISSING_TOOL if isinstance(err, MissingToolError) else EXIT_BAD_INPUT


def _resolve_graph_names(opts: argparse.Namespace) -> None:
    """Graph arguments that name a shipped graph (``tabletop``) become its file."""
    from graphkit.shipped import resolve_graph
    if opts.command in ("run", "compare", "viz"):
        opts.file = resolve_graph(opts.file)
    elif opts.command == "check":
        opts.files = [resolve_graph(f) for f in opts.files]


def _print_problems(problems: list[Any], source: str | None = None) -> None:
    errors = [p for p in problems if p.severity == "error"]
    for p in problems:
        print(str(p), file=sys.stderr)
    if errors:
        where = f" in {source}" if source else ""
        n = len(errors)
        print(f"{n} error{'s' if n != 1 else ''}{where}; nothing was run", file=sys.stderr)


def _load(opts: argparse.Namespace, path: str):
    from graphkit.build import load_graph
    return load_graph(path, args=_graph_args(opts), overrides=opts.sets,
                      allow_import=opts.allow_import)


def cmd_check(opts: argparse.Namespace) -> int:
    worst = EXIT_OK
    for path in opts.files:
        try:
            graph = _load(opts, path)
        except GraphCheckError as err:
            _print_problems(err.problems, path)
            worst = EXIT_BAD_INPUT
            continue
        for w in graph.warnings:
            print(str(w), file=sys.stderr)
        n_w = len(graph.warnings)
        print(f"{path}: ok ({len(graph.nodes)} cells, {len(graph.edges)} connections, "
              f"{n_w} warning{'s' if n_w != 1 else ''})")
    return worst


def _default_out(graph_name: str) -> Path:
    return Path("runs") / f"{graph_name}-{time.strftime('%Y%m%d-%H%M%S')}"


def cmd_run(opts: argparse.Namespace) -> int:
    from graphkit.cell import RunContext

    if opts.frames is not None and opts.frames < 0:
        raise UsageError(f"--frames must be >= 0; got {opts.frames}")
    _check_output_files(opts, "stats", "trace", "rerun", "mcap")
    graph = _load(opts, opts.file)
    if not opts.quiet:
        for w in graph.warnings:
            print(str(w), file=sys.stderr)
    if opts.replays:
        graph = _replayed(graph, opts.replays)
    out_dir = Path(opts.out) if opts.out else _default_out(graph.name)
    context = RunContext(out_dir, graph.name, allow_outside=opts.allow_absolute_paths)
    if opts.live:
        if opts.scheduler != "sequential":
            raise UsageError("--live runs with the sequential scheduler (frames are "
                             "taken as they come, newest first)")
        context.live = True
    _check_cluster_options(opts)
    recorder = None
    viewers: list[Any] = []
    if opts.taps or opts.tap_every != 1 or opts.rerun or opts.mcap:
        if opts.scheduler == "dask":
            raise UsageError("--tap, --rerun and --mcap record in this process; they do "
                             "not work with --scheduler dask")
        if not opts.taps:
            raise UsageError("--tap-every, --rerun and --mcap go with --tap cell.port "
                             "(the edges to record)")
        from graphkit.taps import TapRecorder
        from graphkit.viewers import McapRecorder, RerunLogger
        from graphkit.viz import MissingToolError
        try:
            recorder = TapRecorder(graph, opts.taps, out_dir / "taps", opts.tap_every)
            if opts.rerun:
                viewers.append(RerunLogger(graph, opts.taps, opts.rerun))
            if opts.mcap:
                viewers.append(McapRecorder(graph, opts.taps, opts.mcap))
        except MissingToolError:
            raise
        except GraphkitError as err:
            raise UsageError(str(err)) from err
    scheduler, tracer = _scheduler(opts, [o for o in (recorder, *viewers) if o])
    if hasattr(scheduler, "check"):
        try:
            scheduler.check(graph)
        except GraphkitError as err:
            raise UsageError(str(err)) from err
    progress = progress_bar(opts.frames, quiet=opts.quiet or opts.scheduler == "dask")
    failure: CellFailure | None = None
    try:
        result = scheduler.run(graph, frames=opts.frames, context=context,
                               handle_sigint=True,
                               on_frame=progress.advance if progress else None)
    except CellFailure as err:
        failure = err
        result = err.result  # type: ignore[attr-defined]
    except UsageError as err:  # a graph the scheduler cannot run, refused before it ran
        print(f"graphkit: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except GraphkitError as err:  # the dask scheduler's stop at a failing frame
        print(f"graphkit: {err}", file=sys.stderr)
        return EXIT_FAILED
    finally:
        if progress:
            progress.close()
    for viewer in viewers:
        viewer.close()
        print(f"wrote {viewer.path} ({viewer.logged} value(s))", file=sys.stderr)
    if recorder is not None:
        recorder.write_manifests()
        for name, entry in recorder.manifests.items():
            print(f"tapped {name}: {len(entry['frames'])} value(s) in "
                  f"{out_dir / 'taps' / name}", file=sys.stderr)
    if tracer is not None:
        tracer.write(opts.trace)
        print(f"wrote trace {opts.trace} ({len(tracer.events)} events)", file=sys.stderr)
    if opts.stats:
        result.stats.write_json(opts.stats, {"graph": graph.name, "stopped_by":
                                             result.stopped_by,
                                             "failures": [str(f) for f in result.failures],
                                             "warnings": result.warnings})
    if not opts.quiet and not opts.no_timing:
        _print_table(result.stats)
    if result.stats.live is not None and not opts.quiet:
        print(result.stats.live.line(), file=sys.stderr)
    if not opts.quiet:
        for line in result.warnings:
            print(f"warning: {line}", file=sys.stderr)
    for f in result.failures:
        if f is not failure:
            print(f"graphkit: {f}", file=sys.stderr)
    summary = (f"{graph.name}: {result.iterations} iteration(s), {result.skipped} skipped, "
               f"stopped by {result.stopped_by}")
    print(summary, file=sys.stderr)
    if failure is not None:
        print(f"graphkit: {failure}", file=sys.stderr)
        _print_cause(failure)
        return EXIT_BAD_INPUT if isinstance(failure.cause, InputError) else EXIT_FAILED
    if result.stopped_by == "interrupt":
        return EXIT_INTERRUPTED
    return EXIT_FAILED if result.failures else EXIT_OK


def _replayed(graph: Any, replays: list[str]) -> Any:
    from graphkit.taps import replay_graph
    folders = {}
    for text in replays:
        name, eq, folder = text.partition("=")
        if not eq or "." not in name or not folder:
            raise UsageError(f"--replay '{text}' must look like cell.port=TAPDIR")
        folders[name.strip()] = folder.strip()
    try:
        return replay_graph(graph, folders)
    except GraphCheckError:
        raise
    except GraphkitError as err:
        raise UsageError(str(err)) from err


def _scheduler(opts: argparse.Namespace, observers: list[Any]) -> tuple[Any, Any]:
    """The scheduler the run options ask for, and its tracer (or None)."""
    from graphkit.schedulers import SequentialScheduler
    threaded_only = {"--threads": opts.threads is not None, "--queue": bool(opts.queues),
                     "--queue-size": opts.queue_size != 4}
    if opts.scheduler != "threaded" and any(threaded_only.values()):
        given = next(k for k, v in threaded_only.items() if v)
        raise UsageError(f"{given} needs --scheduler threaded")
    tracer = None
    if opts.trace:
        if opts.scheduler == "dask":
            raise UsageError("--trace records this process's threads; it does not work "
                             "with --scheduler dask (use the Dask dashboard)")
        from graphkit.trace import Tracer
        tracer = Tracer()
        observers = [tracer, *observers]
    if opts.scheduler == "dask":
        from graphkit.schedulers.dask_scheduler import DaskScheduler
        return DaskScheduler(opts.workers, opts.address, opts.on_error,
                             not opts.no_timing), None
    if opts.scheduler == "threaded":
        from graphkit.schedulers.threaded import ThreadedScheduler
        if opts.threads is not None and opts.threads < 1:
            raise UsageError(f"--threads must be >= 1; got {opts.threads}")
        if opts.queue_size < 1:
            raise UsageError(f"--queue-size must be >= 1; got {opts.queue_size}")
        policies = {}
        for text in opts.queues:
            target, eq, policy = text.partition("=")
            if not eq or "." not in target:
                raise UsageError(f"--queue '{text}' must look like cell.port=drop-oldest")
            policies[target.strip()] = policy.strip()
        try:
            return ThreadedScheduler(opts.threads, opts.queue_size, policies,
                                     opts.on_error, not opts.no_timing, observers), tracer
        except GraphkitError as err:
            raise UsageError(str(err)) from err
    return SequentialScheduler(timing=not opts.no_timing, on_error=opts.on_error,
                               observers=observers), tracer


def _print_cause(failure: CellFailure) -> None:
    """The traceback of an unexpected exception; our own errors already say it all."""
    import traceback
    if isinstance(failure.cause, GraphkitError):
        return
    tb = "".join(traceback.format_exception(failure.cause))
    print("  caused by:\n" + "\n".join("    " + line for line in tb.rstrip().splitlines()),
          file=sys.stderr)


def _print_table(stats: Any) -> None:
    from rich.console import Console
    from rich.table import Table
    table = Table(title=f"timing over {stats.frames} frame(s)", title_justify="left")
    for i, col in enumerate(stats.TABLE_HEADER):
        table.add_column(col, justify="left" if i < 2 else "right")
    for row in stats.table_rows():
        table.add_row(*row)
    console = Console(stderr=True)
    if not console.is_terminal:
        console = Console(stderr=True, width=120)
    console.print(table)


def _check_output_files(opts: argparse.Namespace, *names: str) -> None:
    """Options naming a file to write must not name a folder, nor sit in a missing one
    that cannot be made — said before anything runs, not as a traceback after."""
    for name in names:
        value = getattr(opts, name, None)
        if not value:
            continue
        path = Path(value)
        option = "-o" if name == "output" else "--" + name.replace("_", "-")
        if path.is_dir():
            raise UsageError(f"{option} {value}: is a folder; give a file name")
        if path.parent.exists() and not path.parent.is_dir():
            raise UsageError(f"{option} {value}: '{path.parent}' is not a folder")


def _graph_args(opts: argparse.Namespace) -> dict[str, Any]:
    from graphkit.build import parse_arg
    args = {}
    for text in opts.args:
        try:
            name, value = parse_arg(text)
        except ValueError as err:
            raise UsageError(str(err)) from err
        args[name] = value
    return args


def cmd_compare(opts: argparse.Namespace) -> int:
    from graphkit import compare
    if opts.frames is not None and opts.frames < 1:
        raise UsageError(f"--frames must be >= 1; got {opts.frames}")
    _check_cluster_options(opts)
    variants = compare.make_variants(opts.vary)
    name = Path(opts.file).stem
    out_dir = Path(opts.out) if opts.out else Path("runs") / (
        f"compare-{name}-{time.strftime('%Y%m%d-%H%M%S')}")

    def report(r: Any) -> None:
        if not opts.quiet:
            shown = ", ".join(f"{k} {v:.3f}" for k, v in r.metrics.items())
            print(f"  {r.variant.name}: {r.frames} frame(s), {r.ms_per_frame:.1f} ms/frame"
                  + (f", {shown}" if shown else ""), file=sys.stderr)

    client = cluster = None
    scheduler = None
    try:
        if opts.scheduler == "dask":
            from distributed import Client, LocalCluster

            from graphkit.schedulers.dask_scheduler import DaskScheduler
            if opts.address is None:
                cluster = LocalCluster(n_workers=opts.workers or 2, threads_per_worker=1,
                                       processes=True, dashboard_address=None)
            client = Client(opts.address or cluster)
            scheduler = DaskScheduler(on_error="skip", client=client)
        bar = progress_bar(opts.frames, "frames (all variants)",
                           quiet=opts.quiet or scheduler is not None)
        try:
            results = compare.run_compare(opts.file, variants, frames=opts.frames,
                                          out_dir=out_dir, base_sets=opts.sets,
                                          args=_graph_args(opts),
                                          allow_import=opts.allow_import,
                                          scheduler=scheduler, on_variant=report,
                                          on_frame=bar.advance if bar else None)
        finally:
            if bar:
                bar.close()
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    metric = compare.choose_metric(results, opts.metric)
    header, rows = compare.table_rows(results)
    _print_rows(f"{opts.file}: {len(results)} variant(s)", header, rows)
    paths = compare.write_reports(opts.file, results, metric, out_dir)
    if metric is None:
        print("warning: no cell emitted 'metrics' (add an evaluation cell such as "
              "SegmentationScore); only timings were compared", file=sys.stderr)
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return EXIT_FAILED if any(r.failures for r in results) else EXIT_OK


def _check_cluster_options(opts: argparse.Namespace) -> None:
    if opts.scheduler != "dask" and (opts.workers is not None or opts.address is not None):
        raise UsageError("--workers and --address need --scheduler dask")
    if opts.workers is not None and opts.workers < 1:
        raise UsageError(f"--workers must be >= 1; got {opts.workers}")


def _print_rows(title: str, header: list[str], rows: list[list[str]]) -> None:
    from rich.console import Console
    from rich.table import Table
    table = Table(title=title, title_justify="left")
    for i, col in enumerate(header):
        table.add_column(col, justify="left" if i == 0 else "right")
    for row in rows:
        table.add_row(*row)
    console = Console()
    if not console.is_terminal:
        console = Console(width=140)
    console.print(table)


def cmd_cells(opts: argparse.Namespace) -> int:
    from graphkit.registry import default_registry
    loaded = default_registry().load_all()
    width = max((len(n) for n in loaded), default=4)
    for name, cls in loaded.items():
        if isinstance(cls, Exception):
            print(f"{name:<{width}}  (broken: {cls})")
        else:
            print(f"{name:<{width}}  {cls.summary()}")
    return EXIT_OK


def cmd_inspect(opts: argparse.Namespace) -> int:
    from graphkit.describe import describe_cell
    from graphkit.errors import RegistryError
    from graphkit.registry import default_registry
    try:
        cls = default_registry().get(opts.name)
    except RegistryError as err:
        raise UsageError(str(err)) from err
    print(describe_cell(cls, opts.name))
    return EXIT_OK


def cmd_viz(opts: argparse.Namespace) -> int:
    _check_output_files(opts, "output", "html")
    if not opts.output and not opts.html:
        raise UsageError("say what to write: -o graph.svg|.dot|.png and/or --html report.html")
    if (opts.run or opts.out) and not opts.html:
        raise UsageError("--run and --out go with --html")
    if opts.frames < 1:
        raise UsageError(f"--frames must be >= 1; got {opts.frames}")
    graph = _load(opts, opts.file)
    if opts.output:
        from graphkit.viz import write_viz
        print(f"wrote {write_viz(graph, opts.output)}")
    if opts.html:
        from graphkit.report import write_report
        out = write_report(graph, opts.html, run=opts.run, frames=opts.frames,
                           source=opts.file, out_dir=Path(opts.out) if opts.out else None)
        print(f"wrote {out}")
    return EXIT_OK


def cmd_schema(opts: argparse.Namespace) -> int:
    from graphkit.registry import default_registry
    from graphkit.spec import json_schema
    params = {}
    for name, cls in default_registry().load_all().items():
        if not isinstance(cls, Exception):
            params[name] = cls.Params.model_json_schema()
    print(json.dumps(json_schema(params), indent=2))
    return EXIT_OK


COMMANDS = {"run": cmd_run, "compare": cmd_compare, "check": cmd_check, "cells": cmd_cells, "inspect": cmd_inspect,
            "viz": cmd_viz, "schema": cmd_schema}

if __name__ == "__main__":
    sys.exit(main())
