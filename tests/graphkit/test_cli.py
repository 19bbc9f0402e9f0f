"""The graphkit command line, called in-process through ``main``."""

import json

from graphkit.cli import main
from tests.conftest import GRAPHS, REPO

HELLO = str(REPO / "graphs" / "hello.yaml")


def _write(tmp_path, text, name="g.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_run_hello_prints_and_exits_zero(capsys):
    assert main(["run", HELLO, "--frames", "3"]) == 0
    captured = capsys.readouterr()
    assert captured.out.splitlines() == ["frame 0: count = 0", "frame 1: count = 1",
                                         "frame 2: count = 2"]
    assert "timing over 3 frame(s)" in captured.err
    assert "stopped by frames" in captured.err


def test_run_until_end_of_stream_with_arg(capsys):
    assert main(["run", HELLO, "--arg", "limit=2", "-q"]) == 0
    assert capsys.readouterr().out.count("\n") == 2


def test_set_overrides_a_param(capsys):
    assert main(["run", HELLO, "-q", "--set", "show.format=n={value}", "--frames", "2"]) == 0
    assert capsys.readouterr().out == "n=0\nn=1\n"


def test_stats_json_has_per_cell_timing(tmp_path, capsys):
    stats = tmp_path / "stats.json"
    assert main(["run", HELLO, "-q", "--stats", str(stats)]) == 0
    data = json.loads(stats.read_text())
    assert data["frames"] == 5 and data["stopped_by"] == "end-of-stream"
    cells = {c["cell"]: c for c in data["cells"]}
    assert set(cells) == {"counter", "show"}
    for key in ("calls", "total_ms", "mean_ms", "median_ms", "p95_ms", "share"):
        assert key in cells["show"]
    assert cells["show"]["calls"] == 5


def test_swapped_cell_type_drops_params_that_do_not_apply(capsys):
    assert main(["check", HELLO, "--set", "show.cell=Passthrough"]) == 0
    err = capsys.readouterr().err
    assert ("hello.yaml:11:14: warning: param 'format' of cell 'show' does not apply to "
            "Passthrough (set by --set show.cell=Passthrough); dropped") in err


def test_swapped_cell_type_still_checks_explicit_params(capsys):
    assert main(["check", HELLO, "--set", "show.cell=Gate", "--set", "show.invert=3"]) == 2
    err = capsys.readouterr().err
    assert "--set show.invert=3: param 'invert' of cell 'show' (Gate) must be a valid " \
           "boolean" in err
    assert "(cell type set by --set show.cell=Gate)" in err


def test_swapped_cell_type_ports_checked(tmp_path, capsys):
    g = _write(tmp_path, "cells:\n  c: {cell: Counter}\n  p: {cell: Print}\n"
                         "connections:\n  - c.count -> p.value\n")
    assert main(["check", g, "--set", "p.cell=Gate"]) == 2
    err = capsys.readouterr().err
    assert "required input 'p.open' of Gate is not connected" in err
    assert main(["check", g, "--set", "p.cell=Passthrough"]) == 0


def test_bad_set_syntax_exits_2(capsys):
    assert main(["check", HELLO, "--set", "showformat"]) == 2
    assert "must look like cell.param=value" in capsys.readouterr().err


def test_bad_set_value_names_the_option(capsys):
    assert main(["check", HELLO, "--set", "counter.step=0"]) == 2
    assert ("--set counter.step=0: param 'step' of cell 'counter' (Counter) must not be 0"
            in capsys.readouterr().err)


def test_unknown_arg_exits_2(capsys):
    assert main(["run", HELLO, "--arg", "limt=3"]) == 2
    err = capsys.readouterr().err
    assert "--arg limt: graph" in err and "did you mean 'limit'?" in err


def test_negative_frames_exits_2(capsys):
    assert main(["run", HELLO, "--frames", "-1"]) == 2
    assert "--frames must be >= 0" in capsys.readouterr().err


def test_unknown_option_exits_2(capsys):
    assert main(["run", HELLO, "--frame", "3"]) == 2
    assert "unrecognized arguments" in capsys.readouterr().err


def test_failing_cell_exit_1_names_cell_and_frame_and_keeps_outputs(tmp_path, capsys):
    g = _write(tmp_path, "cells:\n  c: {cell: Counter, params: {stop: 5}}\n"
                         "  x: {cell: 'tests.graphkit.failing_cells:ExplodeAt'}\n"
                         "  w: {cell: 'tests.graphkit.failing_cells:WriteLines'}\n"
                         "connections:\n  - c.count -> x.value\n  - x.value -> w.value\n")
    out, stats = tmp_path / "out", tmp_path / "stats.json"
    assert main(["run", g, "--out", str(out)]) == 2  # imports refused by default
    assert "--allow-import" in capsys.readouterr().err
    code = main(["run", g, "--allow-import", "--out", str(out), "--stats", str(stats), "-q"])
    assert code == 1
    err = capsys.readouterr().err
    assert "cell 'x' (ExplodeAt) failed in frame 2: ZeroDivisionError" in err
    assert "inputs: value=2" in err
    assert sorted(p.name for p in out.iterdir()) == ["out-0.txt", "out-1.txt"]
    assert json.loads(stats.read_text())["stopped_by"] == "error"


def test_on_error_skip_goes_on(tmp_path, capsys):
    g = _write(tmp_path, "cells:\n  c: {cell: Counter, params: {stop: 4}}\n"
                         "  x: {cell: 'tests.graphkit.failing_cells:ExplodeAt'}\n"
                         "  w: {cell: 'tests.graphkit.failing_cells:WriteLines'}\n"
                         "connections:\n  - c.count -> x.value\n  - x.value -> w.value\n")
    out = tmp_path / "out"
    code = main(["run", g, "--allow-import", "--on-error", "skip", "--out", str(out), "-q"])
    assert code == 1  # finished, but a frame failed
    assert sorted(p.name for p in out.iterdir()) == ["out-0.txt", "out-1.txt", "out-2.txt"]
    assert "4 iteration(s), 1 skipped" in capsys.readouterr().err


def test_sink_cannot_escape_the_output_folder(tmp_path, capsys):
    g = _write(tmp_path, "cells:\n  c: {cell: Counter, params: {stop: 1}}\n"
                         "  w:\n    cell: 'tests.graphkit.failing_cells:WriteLines'\n"
                         "    params: {name: ../escaped}\n"
                         "connections:\n  - c.count -> w.value\n")
    code = main(["run", g, "--allow-import", "--out", str(tmp_path / "out"), "-q"])
    assert code == 1
    assert "escapes the run folder" in capsys.readouterr().err
    assert not (tmp_path / "escaped-0.txt").exists()


def test_default_output_folder_is_under_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    g = _write(tmp_path, "cells:\n  c: {cell: Counter, params: {stop: 1}}\n"
                         "  w: {cell: 'tests.graphkit.failing_cells:WriteLines'}\n"
                         "connections:\n  - c.count -> w.value\n", "demo.yaml")
    assert main(["run", g, "--allow-import", "-q"]) == 0
    (run_dir,) = (tmp_path / "runs").iterdir()
    assert run_dir.name.startswith("demo-") and (run_dir / "out-0.txt").exists()


def test_check_several_files(capsys):
    assert main(["check", HELLO, str(GRAPHS / "with_sub.yaml")]) == 0
    assert capsys.readouterr().out.count(": ok (") == 2
    assert main(["check", HELLO, str(GRAPHS / "cycle.yaml")]) == 2


def test_cells_lists_builtins_with_summaries(capsys):
    assert main(["cells"]) == 0
    out = capsys.readouterr().out
    assert "Counter" in out and "Emit start, start+step" in out


def test_inspect_shows_ports_types_and_param_bounds(capsys):
    assert main(["inspect", "EveryN"]) == 0
    out = capsys.readouterr().out
    assert "Inputs:\n  value: Any — what to pass" in out
    assert "n: int = 1, >= 1" in out
    assert "Period in iterations." in out


def test_inspect_unknown_suggests(capsys):
    assert main(["inspect", "Gat"]) == 2
    assert "did you mean 'Gate'?" in capsys.readouterr().err


def test_schema_is_json_with_cells_and_params(capsys):
    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert "cells" in schema["properties"]
    cell_def = schema["$defs"]["CellSpec"]
    assert "Counter" in cell_def["properties"]["cell"]["anyOf"][0]["enum"]
    rule = next(r for r in cell_def["allOf"]
                if r["if"]["properties"]["cell"]["const"] == "EveryN")
    assert rule["then"]["properties"]["params"]["properties"]["n"]["minimum"] == 1


def test_viz_writes_dot(tmp_path, capsys):
    out = tmp_path / "g.dot"
    assert main(["viz", str(GRAPHS / "with_sub.yaml"), "-o", str(out)]) == 0
    text = out.read_text()
    assert '"counter":"count":s -> "thin/pick":"value":n [label="int"]' in text
    assert 'subgraph "cluster_thin"' in text


def test_viz_svg_without_graphviz_is_a_clear_error(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("shutil.which", lambda name: None)
    assert main(["viz", HELLO, "-o", str(tmp_path / "g.svg")]) == 3
    assert "needs Graphviz's 'dot' program" in capsys.readouterr().err


def test_version_and_help(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("graphkit ")
    assert main([]) == 2


def test_ctrl_c_stops_cleanly_and_still_writes_stats(tmp_path):
    import signal
    import subprocess
    import sys
    import time
    g = _write(tmp_path, "cells:\n  c: {cell: Counter}\n"
                         "  s: {cell: 'tests.graphkit.failing_cells:Slow'}\n"
                         "  w: {cell: 'tests.graphkit.failing_cells:WriteLines'}\n"
                         "connections:\n  - c.count -> s.value\n  - s.value -> w.value\n")
    stats, out = tmp_path / "stats.json", tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "graphkit.cli", "run", g, "--allow-import",
                             "--out", str(out), "--stats", str(stats)], cwd=REPO,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while not (out.exists() and any(out.iterdir())) and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "stopped by interrupt" in err
    data = json.loads(stats.read_text())
    assert data["stopped_by"] == "interrupt" and data["frames"] >= 1
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]


FAILING = ("cells:\n  c: {cell: Counter, params: {stop: 5}}\n"
           "  x: {cell: 'tests.graphkit.failing_cells:ExplodeAt'}\n"
           "  w: {cell: 'tests.graphkit.failing_cells:WriteLines'}\n"
           "connections:\n  - c.count -> x.value\n  - x.value -> w.value\n")


def test_threaded_failure_keeps_earlier_frames_like_sequential(tmp_path, capsys):
    g = _write(tmp_path, FAILING)
    out = tmp_path / "out"
    code = main(["run", g, "--allow-import", "--scheduler", "threaded", "--out", str(out),
                 "-q"])
    assert code == 1
    assert "cell 'x' (ExplodeAt) failed in frame 2" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["out-0.txt", "out-1.txt"]


def test_trace_has_a_span_per_cell_call(tmp_path, capsys):
    trace = tmp_path / "t.json"
    for scheduler in ("sequential", "threaded"):
        assert main(["run", HELLO, "--arg", "limit=3", "-q", "--scheduler", scheduler,
                     "--trace", str(trace)]) == 0
        events = json.loads(trace.read_text())["traceEvents"]
        spans = [e for e in events if e.get("cat") == "cell"]
        shown = sorted(e["args"]["frame"] for e in spans if e["name"] == "show")
        counted = sorted(e["args"]["frame"] for e in spans if e["name"] == "counter")
        assert shown == [0, 1, 2]
        assert counted == [0, 1, 2, 3]  # the fourth call ends the stream
        assert {e["ph"] for e in spans} == {"X"} and all(e["dur"] >= 0 for e in spans)
    capsys.readouterr()


def test_threaded_only_options_need_the_threaded_scheduler(capsys):
    assert main(["run", HELLO, "--queue", "show.value=drop-oldest"]) == 2
    assert "--queue needs --scheduler threaded" in capsys.readouterr().err
    assert main(["run", HELLO, "--scheduler", "threaded", "--queue",
                 "show.value=newest"]) == 2
    assert "must be one of block, drop-oldest" in capsys.readouterr().err
    assert main(["run", HELLO, "--scheduler", "dask", "--trace", "t.json"]) == 2
    assert "does not work with --scheduler dask" in capsys.readouterr().err


def test_output_options_naming_a_folder_are_refused_before_running(tmp_path, capsys):
    assert main(["viz", HELLO, "--html", str(tmp_path)]) == 2
    assert "--html" in capsys.readouterr().err
    assert main(["run", HELLO, "--trace", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()  # nothing ran


def test_compare_missing_file_is_one_clear_error(capsys):
    assert main(["compare", "nope.yaml", "--vary", "a.b=1,2"]) == 2
    err = capsys.readouterr().err
    assert err.count("does not exist") == 1 and "nope.yaml" in err


def test_a_shipped_graph_runs_by_name(capsys, tmp_path):
    assert main(["run", "hello", "-q", "--arg", "limit=2", "--out", str(tmp_path)]) == 0
    assert "frame 1: count = 1" in capsys.readouterr().out
    assert main(["check", "tabletop.yaml"]) == 0


def test_an_unknown_graph_name_lists_the_shipped_ones(capsys):
    assert main(["run", "tabletp"]) == 2
    err = capsys.readouterr().err
    assert "no shipped graph is named 'tabletp'; did you mean 'tabletop'" in err
    assert "(shipped: bin_picking, bin_picking_ppf," in err


def test_set_on_a_cell_inside_a_sub_graph_suggests_its_full_id(capsys):
    assert main(["check", "occlusion_repair", "--set", "kinect.path=x.pcd"]) == 2
    assert "did you mean 'tabletop/kinect'?" in capsys.readouterr().err
